"""``ergorow report``: the paper's figures from bags (an adapter: matplotlib and the bag IO).

:mod:`ergorow_ros.report.figures` draws (arrays in, a matplotlib Figure out),
:mod:`ergorow_ros.report.catalogue` builds the stroke profiles and lists the figures, and
:mod:`ergorow_ros.report.report` processes bags and writes the PNGs, the CSV and the index.
"""
