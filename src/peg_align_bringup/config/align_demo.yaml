# The whole graph's parameters, one section per node (a ROS 2 parameters file: every node
# reads its own section). Used by `launcher` and by launch/align_demo.launch.py. Anything not
# set here takes the node's declared default. align_server's hole_top_z_m and workspace
# follow from puma_sim's table/block heights and workspace unless set here.
puma_sim_node:
  ros__parameters:
    seed: -1                  # -1: the default camera mount; >= 0: a random mount from that seed
    real_time_factor: 1.0     # simulated seconds per wall second
    table_height_m: 0.08
    block_height_m: 0.04
    probe_length_m: 0.11
tracker:
  ros__parameters:
    use_sim_time: true
ellipse_fitter:
  ros__parameters:
    use_sim_time: true
align_server:
  ros__parameters:
    use_sim_time: true
    turn_rate_rad_s: 0.5      # joint-6 rate of the sweeps
    linear_speed_m_s: 0.02    # probe, step and insertion moves
    probe_frames: 5
    timeout_s: 10.0
console:                      # the operator console: started only by `launcher --console`
  ros__parameters:
    host: 127.0.0.1           # localhost only; another address makes the page reachable from the network
    port: 8080
    enable_motion: false      # view only unless set true (tools/demo.sh --console does, on the simulator)
