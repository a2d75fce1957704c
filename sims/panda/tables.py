"""The Panda experiments' metrics as :class:`~factorgraph_ai.sims.table.Table` s, one row per
controller: what the report (and anyone holding the metrics) shows of tracking, interaction
and collision. ``metrics`` maps a controller's title to the metrics of
:func:`~factorgraph_ai.sims.panda.experiments.tracking_metrics` (and its twins)."""

from __future__ import annotations

from functools import partial

import numpy as np

from ..table import Column, Table, format_number

__all__ = ["tracking_table", "interaction_table", "collision_table"]

#: Times at the torque limit and contact times are shown to 3 significant digits, the rest to 4.
_three_digits = partial(format_number, digits=3)


def _yes_no(flag: bool) -> str:
    return "yes" if flag else "no"


def _slash_pair(pair: tuple) -> str:
    return " / ".join(format_number(v) for v in pair)


def tracking_table(metrics: dict, joint: int = 1) -> Table:
    """``joint``'s tracking metrics (1-based), one row per controller."""
    columns = [
        Column("controller"),
        Column("rmse_after_4s", "RMSE q - q_ref, t >= 4 s", "rad"),
        Column("rmse_belief", "RMSE mu - q", "rad"),
        Column("peak_torque", "peak torque", "N m"),
        Column("rms_jerk", "rms jerk", "N m/s"),
    ]
    rows = [
        {"controller": title, **{c.key: m[c.key][joint - 1] for c in columns[1:]}}
        for title, m in metrics.items()
    ]
    return Table(columns, rows, title=f"Reference tracking (joint {joint})")


def interaction_table(metrics: dict, joint: int = 3) -> Table:
    """``joint``'s interaction metrics (1-based) and the worst over all joints, one row per controller."""
    columns = [
        Column("overshoot", "overshoot", "rad"),
        Column("largest_overshoot", "largest overshoot of any joint", "rad"),
        Column("peak_torque_hold", "peak torque during the hold", "N m"),
        Column("deviation", "deviation push / pull", "rad", format=_slash_pair),
        Column("final_error", "final error", "rad"),
        Column("time_at_limit", "time at a torque limit, any joint", "s", format=_three_digits),
    ]
    j = joint - 1
    rows = [
        {
            "controller": title,
            "overshoot": m["overshoot_rad"][j],
            "largest_overshoot": np.max(m["overshoot_rad"]),
            "peak_torque_hold": m["peak_torque_hold"][j],
            "deviation": (m["deviation_push_rad"][j], m["deviation_pull_rad"][j]),
            "final_error": m["final_error_rad"][j],
            "time_at_limit": np.max(m["time_at_limit_s"]),
        }
        for title, m in metrics.items()
    ]
    return Table([Column("controller"), *columns], rows, title=f"Interaction (joint {joint})")


def collision_table(metrics: dict) -> Table:
    """Table I's metrics of the step reach, one row per controller."""
    columns = [
        Column("controller"),
        Column("e_ss", unit="rad"),
        Column("settled", format=_yes_no),
        Column("t_s", unit="s"),
        Column("overshoot_pct", "overshoot", "%"),
        Column("rmse_belief", "RMSE mu - q", "rad"),
        Column("contact_time_s", "contact time", "s", format=_three_digits),
    ]
    rows = [{"controller": title, **m} for title, m in metrics.items()]
    return Table(columns, rows, title="Collision")
