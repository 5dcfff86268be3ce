"""Sweeps: grids, seeds independent of workers and order, skipped and failed points, CSV, CLI, Dask."""

import csv
import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings, strategies as st

from independent import footprints
from pso_mission import sweep
from pso_mission.cli import main
from pso_mission.errors import InfeasibleError, InputError
from pso_mission.planners import PLANNERS, register
from pso_mission.planning.scenario import load_scenario

# paper-1 plans in ~0.3 s, and (1950, 1500) / (1500, 1950) are clear of obstacles.
USERS = np.array([[1950.0, 1950.0], [1500.0, 1950.0]])


def comparable(rows):
    return [{k: v for k, v in r.items() if k != "planning_time_s"} for r in rows]


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("paper-1")


@pytest.fixture(scope="module")
def serial_rows(scenario):
    jobs = sweep.make_jobs(scenario, USERS, ["paper", "direct"], n_seeds=1, root_seed=7)
    return jobs, sweep.run_sweep(scenario, jobs, workers=1)


@pytest.mark.parametrize(
    "text,expected",
    [
        ("0:10:3,5", [[0, 5], [5, 5], [10, 5]]),
        ("1,2", [[1, 2]]),
        ("0:1:2,0:1:2", [[0, 0], [1, 0], [0, 1], [1, 1]]),
        (" -5:5:2 , 7:7:1 ", [[-5, 7], [5, 7]]),
    ],
)
def test_parse_grid(text, expected):
    assert sweep.parse_grid(text).tolist() == expected


@pytest.mark.parametrize("text", ["", "1", "0:10,5", "0:10:0,1", "10:0:3,1", "0:10:2.5,1", "a:b:c,1", "0:1:2,0:1:2,3",
                                  "nan,1", "0:1:1000000,0:1:1000"])
def test_parse_grid_rejects(text):
    with pytest.raises(InputError):
        sweep.parse_grid(text)


@settings(max_examples=50, deadline=None)
@given(x0=st.floats(-1e4, 1e4), dx=st.floats(1, 1e4), nx=st.integers(1, 6), y=st.floats(-1e4, 1e4))
def test_parse_grid_property(x0, dx, nx, y):
    grid = sweep.parse_grid(f"{x0!r}:{x0 + dx!r}:{nx},{y!r}")
    assert grid.shape == (nx, 2)
    assert np.all(grid[:, 1] == y)
    assert grid[0, 0] == x0 and (nx == 1 or grid[-1, 0] == pytest.approx(x0 + dx))


def test_default_grid_is_in_the_north_east_quarter(scenario):
    grid = sweep.default_grid(scenario)
    assert grid.shape == (9, 2)
    assert np.all(grid >= 1500) and np.all(grid <= 2000)


def test_seeds_are_spawned_per_point_and_shared_by_planners(scenario):
    jobs = sweep.make_jobs(scenario, USERS, ["paper", "direct"], n_seeds=3, root_seed=1)
    assert len(jobs) == 2 * 3 * 2 and [j.index for j in jobs] == list(range(12))
    by_key = {(j.user_enu, j.seed_index): set() for j in jobs}
    for j in jobs:
        by_key[(j.user_enu, j.seed_index)].add(j.seed)
    assert all(len(seeds) == 1 for seeds in by_key.values())  # paired: same seed for every planner
    seeds = [next(iter(s)) for s in by_key.values()]
    assert len(set(seeds)) == len(seeds)
    # the same root gives the same seeds; a prefix of the grid gets the same seeds
    again = sweep.make_jobs(scenario, USERS[:1], ["direct"], n_seeds=3, root_seed=1)
    assert [j.seed for j in again] == [j.seed for j in jobs if j.user_enu == again[0].user_enu and j.planner == "direct"]
    other = sweep.make_jobs(scenario, USERS, ["paper", "direct"], n_seeds=3, root_seed=2)
    assert [j.seed for j in other] != [j.seed for j in jobs]


def test_make_jobs_rejects_bad_planners_and_seeds(scenario):
    with pytest.raises(InputError, match="unknown planner"):
        sweep.make_jobs(scenario, USERS, ["paper", "nope"])
    with pytest.raises(InputError, match="--seeds"):
        sweep.make_jobs(scenario, USERS, ["paper"], n_seeds=0)


def test_rows_are_feasible_and_meet_the_requirement(scenario, serial_rows):
    jobs, rows = serial_rows
    assert [(r["planner"], r["user_x_m"], r["user_y_m"]) for r in rows] == [
        (j.planner, j.user_enu[0], j.user_enu[1]) for j in jobs
    ]
    start = np.array(scenario.problem.start_enu)
    for row in rows:
        assert row["status"] == "ok", row["message"]
        end = np.array([row["endpoint_x_m"], row["endpoint_y_m"], row["endpoint_z_m"]])
        user = np.array([row["user_x_m"], row["user_y_m"], row["user_z_m"]])
        # no path is shorter than the straight line; paper-1 has E = 0.7 d and t = d / 46
        assert row["distance_m"] >= np.linalg.norm(end - start) - 1e-9
        assert row["energy_j"] == pytest.approx(0.7 * row["distance_m"])
        assert row["time_s"] == pytest.approx(row["distance_m"] / 46)
        theta = math.degrees(math.asin((end[2] - user[2]) / np.linalg.norm(end - user)))
        plos = 0.36 * max(theta - 15, 0) ** 0.21
        assert row["plos"] == pytest.approx(plos, abs=1e-12)
        if row["planner"] == "paper":
            assert plos >= 0.83 - 1e-9
        else:  # direct flies to B
            assert np.allclose(end, user + [0, 0, 800])
    # the serving region saves distance at every point (the point of the paper)
    for user in USERS:
        d = {r["planner"]: r["distance_m"] for r in rows if (r["user_x_m"], r["user_y_m"]) == tuple(user)}
        assert d["paper"] < d["direct"]


def test_pool_gives_the_same_rows_as_serial(scenario, serial_rows):
    jobs, rows = serial_rows
    seen = []
    pooled = sweep.run_sweep(scenario, list(reversed(jobs)), workers=2, on_done=seen.append)
    assert len(seen) == len(jobs)
    assert comparable(pooled) == comparable(rows)  # back in job order, whatever the order of submission


def test_user_inside_an_obstacle_is_skipped_with_reason(scenario):
    inside = np.array([[275.0, 575.0]])  # centre of obstacle 0
    geom, _ = footprints(scenario.problem.world)[0]
    assert shapely.contains_xy(geom, *inside[0])  # independent check that it is inside
    rows = sweep.run_sweep(scenario, sweep.make_jobs(scenario, inside, ["paper"]), workers=1)
    assert rows[0]["status"] == "user_inside_obstacle" and "[0]" in rows[0]["message"]
    assert math.isnan(rows[0]["distance_m"])


def test_outside_area_and_planner_failure_are_recorded(scenario):
    @register("test-fails")
    def fails(problem, rng, options):
        raise InfeasibleError("no way through\nsecond line")

    try:
        jobs = sweep.make_jobs(scenario, np.array([[5000.0, 5000.0], [1950.0, 1950.0]]), ["test-fails"])
        rows = sweep.run_sweep(scenario, jobs, workers=1)
    finally:
        PLANNERS.pop("test-fails")
    assert rows[0]["status"] == "user_outside_area" and "outside" in rows[0]["message"]
    assert rows[1]["status"] == "infeasible" and rows[1]["message"] == "no way through"


def test_csv_round_trip(tmp_path, serial_rows):
    _, rows = serial_rows
    rows = rows + [dict(rows[0], status="skipped", message='inside, "quoted"', distance_m=math.nan)]
    sweep.rows_to_csv(tmp_path / "s.csv", rows)
    back = sweep.read_rows_csv(tmp_path / "s.csv")
    assert len(back) == len(rows)
    for a, b in zip(rows, back):
        for key in sweep.CSV_COLUMNS:
            if isinstance(a[key], float) and math.isnan(a[key]):
                assert math.isnan(b[key])
            elif key in ("scenario", "planner", "status", "message"):
                assert b[key] == a[key]
            else:
                assert b[key] == float(a[key])


def test_cli_sweep_2x2_writes_csv_and_figure(capsys, tmp_path):
    pytest.importorskip("matplotlib")
    prefix = tmp_path / "sw"
    code = main(["sweep", "--scenario", "paper-1", "--grid", "1500:1950:2,1500:1950:2", "--planner", "paper,direct",
                 "--jobs", "1", "--quiet", "--out", str(prefix)])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert err == ""  # --quiet: no progress bar
    with open(f"{prefix}.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 2 * 2 * 2
    assert {r["planner"] for r in rows} == {"paper", "direct"}
    assert {(float(r["user_x_m"]), float(r["user_y_m"])) for r in rows} == {(1500, 1500), (1950, 1500), (1500, 1950), (1950, 1950)}
    assert all(r["status"] in ("ok", "user_inside_obstacle", "user_outside_area", "infeasible") and (r["status"] == "ok" or r["message"]) for r in rows)
    assert (tmp_path / "sw.png").read_bytes()[:4] == b"\x89PNG"
    assert "distance (m)" in out and "rows written" in out


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--grid", "1:2"], "--grid"),
        (["--planner", "paper,nope"], "unknown planner"),
        (["--jobs", "0"], "--jobs"),
        (["--seeds", "0"], "--seeds"),
        (["--out", "/nonexistent-dir/x"], "does not exist"),
        (["--jobs", "2", "--dask", "tcp://127.0.0.1:1"], "exclude"),
    ],
)
def test_cli_sweep_bad_input_is_one_line_exit_2(capsys, argv, needle):
    code = main(["sweep", "--scenario", "paper-1", "--no-figure", *argv])
    out, err = capsys.readouterr()
    assert code == 2
    assert needle in err and len(err.strip().splitlines()) == 1


def test_dask_local_cluster_gives_the_same_rows(scenario, serial_rows, tmp_path, capsys):
    pytest.importorskip("distributed")
    from distributed import LocalCluster

    jobs, rows = serial_rows
    # threads in this process over the in-process transport: no start-up cost, no socket opened
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("inproc://")
        seen = []
        remote = sweep.run_sweep(scenario, jobs, dask_address=cluster.scheduler_address, on_done=seen.append)
        prefix = tmp_path / "d"
        code = main(["sweep", "--scenario", "paper-1", "--grid", "1950,1950", "--planner", "paper", "--quiet",
                     "--no-figure", "--dask", cluster.scheduler_address, "--out", str(prefix)])
    assert len(seen) == len(jobs)
    assert comparable(remote) == comparable(rows)
    assert code == 0
    with open(f"{prefix}.csv", newline="") as handle:
        assert [r["status"] for r in csv.DictReader(handle)] == ["ok"]


def test_dask_bad_address_is_a_clear_input_error(scenario):
    pytest.importorskip("distributed")
    jobs = sweep.make_jobs(scenario, USERS[:1], ["paper"])
    with pytest.raises(InputError, match="Dask scheduler at nonsense"):
        sweep.run_sweep(scenario, jobs, dask_address="nonsense")


def test_user_within_the_clearance_margin_is_not_skipped(scenario):
    from pso_mission.model.world import Clearance

    wide = scenario.with_problem(world=scenario.problem.world.with_clearance(Clearance(horizontal_m=30.0)))
    # 10 m east of obstacle 0's east face (x = 425): inside the UAV's margin, outside the building
    jobs = sweep.make_jobs(wide, np.array([[435.0, 575.0]]), ["direct"])
    row = sweep.run_job(wide, jobs[0])
    assert row["status"] not in ("user_inside_obstacle", "user_outside_area"), row["message"]
