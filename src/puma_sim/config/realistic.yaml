# puma_sim_node preset "realistic": a scene and camera as hard as a real cell's.
# An overlay: only what differs from the defaults (config/puma_sim.yaml).
#   launcher --preset realistic          (also tools/demo.sh and the benchmarks: --preset realistic)
#   ros2 launch peg_align_bringup align_demo.launch.py preset:=realistic
#   ros2 run puma_sim puma_sim_node --ros-args --params-file <share>/puma_sim/config/realistic.yaml
puma_sim_node:
  ros__parameters:
    # machined aluminium block on a painted steel table, lit by a fixed lamp, with shadows
    scene_style: machined
    # a small wide-angle M12 lens: barrel distortion, slight decentring, dark corners
    distortion_k1: -0.2
    distortion_k2: 0.03
    distortion_p1: 0.001
    distortion_p2: -0.0008
    vignetting: 0.3
    # 10 ms exposure: motion blur while the arm moves
    exposure_s: 0.01
    # a small CMOS sensor at 8 bits: read noise 1.5 grey levels, shot noise 0.05 grey^2 per grey
    # level (about 3 grey levels at the table's brightness), and the optics' softness
    noise_sigma: 1.5
    shot_noise_gain: 0.05
    blur_sigma_px: 0.5
