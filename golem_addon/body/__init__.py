"""Body model and kinematics: skeleton, IK and smoothing. Pure (numpy), never imports bpy."""
