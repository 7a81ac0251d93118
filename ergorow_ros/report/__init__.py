"""``ergorow report``: the paper's figures from bags (an adapter: matplotlib and the bag IO).

:mod:`ergorow_ros.report.figures` draws (arrays in, a matplotlib Figure out);
:mod:`ergorow_ros.report.report` processes bags, builds the stroke profiles, the CSV and the
index page.
"""
