"""Argument helpers of the command line (``ctr_casadi.cli.arguments``) that the subcommands share."""

import argparse

import pytest

from ctr_casadi.apps.rerun_logging import RerunSink
from ctr_casadi.cli.arguments import add_model_arguments, add_rerun_arguments, sink_from_args


def test_sink_arguments():
    parser = argparse.ArgumentParser()
    add_rerun_arguments(parser)
    assert sink_from_args(parser.parse_args([])) is None
    assert sink_from_args(parser.parse_args(["--rerun", "x.rrd"])) == RerunSink.save("x.rrd")
    assert sink_from_args(parser.parse_args(["--rerun-spawn"])).kind == "spawn"
    served = sink_from_args(parser.parse_args(["--rerun-serve", "--rerun-grpc-port", "9877"]))
    assert (served.kind, served.grpc_port) == ("serve", 9877)
    with pytest.raises(SystemExit):  # mutually exclusive
        parser.parse_args(["--rerun", "x.rrd", "--rerun-spawn"])
    with pytest.raises(ValueError, match="--rerun"):
        sink_from_args(parser.parse_args(["--rerun", "x.txt"]))


def test_order_accepts_the_pcs_orders():
    parser = argparse.ArgumentParser()
    add_model_arguments(parser)
    for order in (1, 2, 4):
        args = parser.parse_args(["--model", "pcs", "--order", str(order), "--pieces", "2"])
        assert args.order == order
    with pytest.raises(SystemExit):
        parser.parse_args(["--order", "3"])
