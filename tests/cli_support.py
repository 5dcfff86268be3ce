"""What the command-line tests share: a home with its ``--home`` argument, users given as
local metres, and ``run``, which calls ``main(argv)`` the way a shell would."""

from __future__ import annotations

import numpy as np

from pso_mission.cli import main
from pso_mission.model.geodesy import GeoPoint, enu_to_geodetic

HOME = GeoPoint(47.397742, 8.545594, 488.0)
HOME_ARG = "47.397742,8.545594,488"


def user_arg(x_m: float, y_m: float, home: GeoPoint = HOME) -> str:
    """``--user`` for the point ``x_m`` east, ``y_m`` north of ``home``, on the ground."""
    lat, lon, _ = enu_to_geodetic(np.array([[x_m, y_m, 0.0]]), home)[0]
    return f"{lat:.7f},{lon:.7f}"


USER_ARG = user_arg(330, 345)


def run(capsys, *argv) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of ``pso-mission ARGV`` (argparse's exits included)."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err
