"""ergorow_ros: online inverse dynamics of a rower on an instrumented ergometer.

The pure core (``model``, ``estimation``, ``stream``, ``analytics``, ``synth``) imports only
numpy/scipy; the adapters (``ros``, ``bag``, ``viz``, ``cli``) wrap it for rclpy, MCAP and
Rerun. See README.md and the design brief for the mechanics (Consiglieri & Pires).
"""

__version__ = '0.1.0'
