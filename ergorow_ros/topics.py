"""Topic names, message type names and joint names: the node's interface in one place."""

JOINT_STATES = 'joint_states'
HANDLE_WRENCH = 'handle/wrench'
SEAT_WRENCH = 'seat/wrench'
STRETCHER_WRENCH = 'stretcher/wrench'
JOINT_TORQUES = 'joint_torques'
JOINT_MOMENTS = 'joint_moments'
KINEMATICS = 'kinematics/filtered'
STROKES = 'strokes'
MARKERS = 'rower/markers'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'

JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
WRENCH_STAMPED_TYPE = 'geometry_msgs/msg/WrenchStamped'
DIAGNOSTIC_ARRAY_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
MARKER_ARRAY_TYPE = 'visualization_msgs/msg/MarkerArray'

FRAME_ID = 'ergometer'

GENERALIZED_NAMES = tuple(f'q{k}' for k in range(1, 9))
"""JointState names for generalised coordinates input."""

ANATOMICAL_NAMES = ('ankle', 'knee', 'lumbosacral', 'thoracolumbar', 'elbow')
"""JointState names for anatomical-angle input (plus ``handle`` and optional extras)."""
HANDLE_NAME = 'handle'
HANDLE_HEIGHT_NAME = 'handle_height'
SHOULDER_NAME = 'shoulder'
