# Parameters of ergorow_node (node name "ergorow"), every one at its default.
#   ergorow_node --ros-args --params-file config/ergorow_node.yaml [-p name:=value ...]
# Descriptions, ranges and choices: docs/node.md or `ergorow node --help`. Floats need a
# decimal point (rclpy refuses 1 for a double parameter). Under another node name
# (-r __node:=...) replace the top key, or use "/**:" to match any node.
ergorow:
  ros__parameters:
    subject:
      preset: paper            # paper | de_leva
      mass_kg: 70.0
      height_m: 1.7
      sex: male                # male | female (de_leva)
      segments_file: ''        # a YAML segment table (config/paper_segments.yaml) replaces the preset
    model:
      representation: 3d       # 3d | 2d
      formulations: [paper, newton_euler]
    estimator:
      mode: adaptive           # adaptive | fixed | channels (fixed per-channel start_windows)
      window_s: 0.2            # mode fixed
      order: 3
      lag_s: 0.06              # <= window_s / 2
      start_window_s: 0.25     # modes adaptive, channels: every channel's first window
      start_windows: []        # e.g. ['q1:0.28', 'handle_fy:0.14'] (an earlier run's windows)
      gap_factor: 3.0
    sync:
      stall_timeout_s: 2.0     # s without any message of a force stream (node clock): stopped
      max_buffer_s: 10.0       # s of stamps a row may wait for its forces
      confirm_samples: 3       # samples from a new time (layout) that make a clock jump (switch)
    plausibility:
      enabled: true            # false = no plausibility checks
      handle_force_n: 3000.0
      seat_force_bw: 3.0       # body weights
      angle_rate_radps: 60.0
      handle_speed_mps: 10.0
      force_rate_nps: 50000.0
      angle_accel_radps2: 5000.0
      torque_nm: 5000.0
    input:
      handle_height_m: 0.17    # used when the joint states carry no handle_height
      elbow_flare_deg: 0.0
      reach_tolerance_m: 0.02
      enforce_seat_constraint: true
      handle_force_sense: on_handle   # on_handle: rower's force on the handle (pull = -y); on_hands: negated at the input
      name_map: []             # e.g. ['enc_hip:lumbosacral', 'chain:handle']
      frame_id: ergometer
    qos:
      reliable_inputs: false   # true for lossless replay (ergorow replay publishes the recorded QoS)
      depth: 1000
      output_depth: 10
    output:
      period_s: 0.02           # 0 = one pipeline step per joint-state message
      marker_rate_hz: 30.0     # rower/markers poses per second of sensor time; 0 = off
    record:
      path: ''                 # '' = off; an existing directory gets ergorow_<date_time>/ per run
      max_bag_size: 0          # bytes; 0 = no split
      max_bag_duration_s: 0.0  # s; 0 = no split
    rerun:
      mode: 'off'              # off | file | spawn | connect | serve
      path: ''
      url: rerun+http://127.0.0.1:9876/proxy
      port: 9877
    diagnostics:
      period_s: 1.0
