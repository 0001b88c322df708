"""Golem's benchmarks: speed and accuracy targets live here, never in timed unit tests.

Run all: ``make bench`` (or ``.venv/bin/python -m bench``); one: ``python -m bench studio``.
Each ``bench/bench_<name>.py`` exposes ``run(quick: bool) -> list[Table]``.
"""
