"""Rerun adapter (the only package that imports rerun): live viewer and .rrd timelines."""

from ergorow_ros.viz.blueprint import make_blueprint
from ergorow_ros.viz.rerun_logger import RerunLogger

__all__ = ['RerunLogger', 'make_blueprint']
