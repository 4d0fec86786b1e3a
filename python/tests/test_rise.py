# SPDX-License-Identifier: BSD-3-Clause
"""The Python bindings against the library and the rise command line."""
import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

import rise

DATASETS = pathlib.Path(os.environ.get("RISE_DATASETS", pathlib.Path(__file__).resolve().parents[3] / "shared" / "datasets"))


def cli_report(tmp_path, args):
    """The `rise` command's --report for args (quiet), to compare the bindings with; skips without RISE_CLI."""
    cli = os.environ.get("RISE_CLI")
    if not cli:
        pytest.skip("RISE_CLI (the rise binary) is not set; ctest sets it")
    report = tmp_path / "report.json"
    subprocess.run([cli, *args, "--quiet", "--report", str(report)], check=True, stdout=subprocess.DEVNULL)
    return json.loads(report.read_text())


def dataset(relative):
    path = DATASETS / relative
    if not path.exists():
        pytest.skip(f"dataset {path} is absent (set RISE_DATASETS to the shared datasets folder)")
    return path


def test_a_problem_built_from_numpy_arrays_is_refined_like_the_file_it_came_from(tmp_path):
    noisy, truth = rise.synthetic_bal(cameras=6, points=150, seed=3)
    # Rebuild it from plain arrays, as a user with their own data would.
    bal = rise.BalProblem(noisy.cameras, noisy.points, noisy.camera_index, noisy.point_index, noisy.observations)
    assert (bal.num_cameras, bal.num_points, bal.num_observations) == (6, noisy.num_points, noisy.num_observations)
    np.testing.assert_array_equal(bal.cameras, noisy.cameras)
    problem, cameras, points = rise.bal_problem(bal, loss="pseudo-huber", scale=1.0)
    assert problem.num_variables == 6 + bal.num_points
    assert problem.num_factors == bal.num_observations
    before = problem.cost()
    summary = rise.solve(problem, method="dogleg", threads=1)
    assert summary.termination == "converged", summary.brief_report()
    assert summary.initial_cost == pytest.approx(before)
    assert summary.final_cost == pytest.approx(problem.cost())
    # The optimum fits the noisy observations at least as well as the truth does.
    at_truth = rise.BalProblem(truth.cameras, truth.points, noisy.camera_index, noisy.point_index, noisy.observations)
    truth_problem, _, _ = rise.bal_problem(at_truth, loss="pseudo-huber", scale=1.0)
    assert summary.final_cost <= truth_problem.cost()
    assert summary.final_cost < before
    assert summary.iterations == len(summary.records)
    # The estimate goes back into the BAL problem and round-trips through a file.
    rise.copy_estimate_to_bal(problem, cameras, points, bal)
    path = tmp_path / "refined.bal"
    rise.write_bal(bal, path)
    again = rise.read_bal(path)
    np.testing.assert_array_equal(again.points, bal.points)
    np.testing.assert_array_equal(again.cameras, bal.cameras)


def test_every_batch_method_runs_and_a_callback_can_stop_it():
    noisy, _ = rise.synthetic_bal(cameras=5, points=80, seed=4)
    costs = {}
    for method in ["dogleg", "gn", "lm", "ceres-lm", "ceres-dogleg"]:
        problem, _, _ = rise.bal_problem(noisy)
        seen = []
        s = rise.solve(problem, method=method, callback=lambda r: seen.append(r.cost))
        assert s.usable, s.brief_report()
        assert len(seen) == s.iterations
        costs[method] = s.final_cost
    assert costs["dogleg"] == pytest.approx(costs["ceres-lm"], rel=1e-3)
    problem, _, _ = rise.bal_problem(noisy)
    s = rise.solve(problem, callback=lambda r: r.iteration < 2)
    assert s.iterations == 2
    assert s.termination == "no_convergence"
    assert s.message == "stopped by callback"


def test_bad_input_raises_instead_of_aborting(tmp_path):
    with pytest.raises(OSError):
        rise.read_bal(tmp_path / "missing.bal")
    bad = tmp_path / "bad.bal"
    bad.write_text("1 1 1\n0 0 1.0\n")
    with pytest.raises(ValueError, match="bad.bal:"):
        rise.read_bal(bad)
    with pytest.raises(ValueError):
        rise.BalProblem(np.zeros((1, 9)), np.zeros((1, 3)), [0], [5], np.zeros((1, 2)))
    with pytest.raises(ValueError):
        rise.BalProblem(np.zeros((1, 8)), np.zeros((1, 3)), [0], [0], np.zeros((1, 2)))
    problem = rise.Problem()
    with pytest.raises(ValueError):
        problem.add_bal_observation(0, 1, 1.0, 2.0)
    p = problem.add_variable("euclidean", "point", [0.0, 0.0, 1.0])
    with pytest.raises(ValueError):
        problem.add_variable("se3", "pose", [0.0, 1.0])
    with pytest.raises(ValueError, match="intrinsics"):
        problem.add_variable("euclidean", "lens", [1.0])
    k = problem.add_variable("euclidean", "intrinsics", [500.0, 0.0])
    assert problem.role(k) == "intrinsics"
    with pytest.raises(ValueError):
        problem.set_values(p, [1.0, 2.0])
    with pytest.raises(ValueError, match="unknown"):
        rise.solve(problem, method="newton")
    with pytest.raises(ValueError):
        rise.solve(problem, method="dogleg", linear_solver="dense")


def first_poses(graph, n):
    """The graph's first n poses and the edges among them, rebuilt from arrays (and which edges those are)."""
    i, j, z, s = graph.edges
    keep = [k for k in range(graph.num_edges) if i[k] < n and j[k] < n]
    return rise.PoseGraph(graph.poses[:n], [i[k] for k in keep], [j[k] for k in keep], z[keep], [s[k] for k in keep]), keep


def test_pose_graph_from_numpy_batch_and_incremental_agree_and_give_covariances(tmp_path):
    path = dataset("posegraph/sphere2500.txt")
    graph = rise.read_pose_graph(path)
    assert (graph.num_poses, graph.num_edges) == (2500, 4949)
    sub, keep = first_poses(graph, 200)
    i, j, z, s = graph.edges
    problem, poses = rise.pose_graph_problem(sub)
    batch = rise.solve(problem, method="dogleg", threads=2)
    assert batch.termination == "converged", batch.brief_report()
    # The same graph one pose per update.
    solver = rise.IncrementalSolver(method="rise")
    for k in range(200):
        init = sub.poses[k]
        solver.add_variable("se3", "pose", init)
        if k == 0:
            solver.set_constant(0)
        for e in keep:
            if j[e] == k and i[e] < k:
                solver.add_se3_between(int(i[e]), k, z[e], s[e])
            elif i[e] == k and j[e] < k:
                solver.add_se3_between(k, int(j[e]), z[e], s[e])
        u = solver.update()
        assert not u.failed, u.message
    # New poses start from the file's chained odometry, not from the estimate
    # (rise posegraph predicts them): a few relinearizations finish the job.
    for _ in range(5):
        assert not solver.relinearize().failed
    assert 0.5 * solver.objective == pytest.approx(batch.final_cost, rel=1e-4)
    cov = solver.covariance()
    assert sorted(cov) == list(range(1, 200))
    assert cov[199].shape == (6, 6)
    np.testing.assert_allclose(cov[199], cov[199].T, atol=1e-15 * np.abs(cov[199]).max())
    assert np.linalg.eigvalsh(cov[199]).min() > 0
    batch_cov = rise.covariance(problem, [199])
    np.testing.assert_allclose(cov[199], batch_cov[199], rtol=0.05)


def test_covariance_needs_a_fixed_gauge_or_the_minimum_norm_one():
    noisy, _ = rise.synthetic_bal(cameras=5, points=60, seed=5)
    problem, cameras, points = rise.bal_problem(noisy)
    rise.solve(problem)
    with pytest.raises(RuntimeError, match="two cameras"):
        rise.covariance(problem)
    free = rise.covariance(problem, [points[0]], gauge="min-norm")
    assert free[points[0]].shape == (3, 3)
    problem.set_constant(cameras[0])
    problem.set_constant(cameras[1])
    held = rise.covariance(problem)
    assert len(held) == 3 + len(points)
    assert held[cameras[2]].shape == (9, 9)
    with pytest.raises(ValueError):
        rise.covariance(problem, [cameras[0]])  # held constant


def test_colmap_text_round_trips(tmp_path):
    model = rise.ColmapModel()
    cam = rise.ColmapCamera()
    cam.camera_id, cam.model, cam.width, cam.height, cam.params = 1, "PINHOLE", 640, 480, [500.0, 500.0, 320.0, 240.0]
    image = rise.ColmapImage()
    image.image_id, image.camera_id, image.name = 1, 1, "a.png"
    image.tvec = np.array([0.1, 0.2, 0.3])
    p2 = rise.ColmapPoint2D()
    p2.xy, p2.point3d_id = np.array([10.5, 20.5]), 7
    image.points2d = [p2]
    point = rise.ColmapPoint3D()
    point.point3d_id, point.xyz, point.rgb, point.error = 7, np.array([1.0, 2.0, 3.0]), [10, 20, 30], 0.5
    t = rise.ColmapTrackElement()
    t.image_id, t.point2d_idx = 1, 0
    point.track = [t]
    model.cameras, model.images, model.points = [cam], [image], [point]
    rise.write_colmap_text(model, tmp_path)
    again = rise.read_colmap_text(tmp_path)
    assert again.cameras[0].params == cam.params
    assert again.images[0].name == "a.png"
    np.testing.assert_array_equal(again.images[0].tvec, image.tvec)
    assert again.points[0].rgb == [10, 20, 30]
    assert again.points[0].track[0].image_id == 1
    image.camera_id = 9  # no such camera
    model.images = [image]
    with pytest.raises(ValueError):
        rise.write_colmap_text(model, tmp_path)


def test_ladybug49_refines_to_the_cost_of_rise_bal(tmp_path):
    path = dataset("bal/ladybug/problem-49-7776-pre.txt.bz2")
    bal = rise.read_bal(path)
    problem, _, _ = rise.bal_problem(bal, loss="pseudo-huber", scale=1.0)
    summary = rise.solve(problem, method="dogleg", threads=2)
    assert summary.usable, summary.brief_report()
    expected = cli_report(tmp_path, ["bal", str(path), "--threads", "2"])
    # Deterministic per thread count: the same iterations, the same cost.
    assert summary.iterations == expected["iterations"]
    assert summary.final_cost == expected["final_cost"]
    assert summary.termination == expected["termination"]


def test_sfm_on_a_staged_sequence_matches_the_command(tmp_path):
    folder = dataset("images/bundler_et")
    seen = []
    result = rise.sfm(folder, threads=1, progress=lambda v: seen.append(v["name"]))
    assert len(seen) == len(result["views"]) == 9
    assert result["registered"] == 9
    assert result["points"].shape[1] == 3 and len(result["points"]) > 500
    assert result["colors"].shape == result["points"].shape
    assert min(result["track_lengths"]) >= 2
    assert all(im["registered"] for im in result["images"])
    assert result["summary"].usable
    expected = cli_report(tmp_path, ["sfm", str(folder), "--threads", "1"])
    assert expected["registered"] == result["registered"]
    assert expected["points"] == len(result["points"])
    with pytest.raises(ValueError, match="min_angle_deg"):
        rise.sfm(folder, min_angle=float("nan"))
    with pytest.raises(ValueError, match="admit_max_error_px"):
        rise.sfm(folder, admit_max_error=0.0)
    with pytest.raises(ValueError, match="local_cameras"):
        rise.sfm(folder, local_cameras=-1)
    # COLMAP's default: points whose tracks span two images leave the model.
    assert result["points_two_view_removed"] > 0
    kept = rise.sfm(folder, threads=1, ignore_two_view_tracks=False)
    assert kept["registered"] == 9
    assert kept["points_two_view_removed"] == 0
    assert len(kept["points"]) > len(result["points"])


def test_the_command_level_solves_take_any_method_online_ones_too():
    noisy, _ = rise.synthetic_bal(cameras=6, points=120, seed=6)
    results = {}
    for method in ["dogleg", "rise", "isam"]:
        bal = rise.BalProblem(noisy.cameras, noisy.points, noisy.camera_index, noisy.point_index, noisy.observations)
        s = rise.solve_bal(bal, method=method, constant_cameras=[0])
        assert s.usable, s.brief_report()
        results[method] = s.final_cost
        assert not np.array_equal(bal.points, noisy.points)  # refined in place
    assert results["rise"] == pytest.approx(results["dogleg"], rel=1e-2)
    with pytest.raises(ValueError):
        rise.solve_bal(noisy, constant_cameras=[99])
    graph, _ = first_poses(rise.read_pose_graph(dataset("posegraph/sphere2500.txt")), 300)
    batch = rise.solve_pose_graph(graph, method="dogleg", threads=2)
    online = rise.solve_pose_graph(graph, method="rise", threads=2)
    assert batch["termination"] == "converged"
    assert online["objective"] == pytest.approx(batch["objective"], rel=1e-4)
    assert online["graph"].poses.shape == (graph.num_poses, 6)


def test_local_steps_are_an_option_of_the_online_solver():
    with pytest.raises(ValueError):
        rise.IncrementalSolver(method="rise", preset="bundle_adjustment", local_cameras=-2)
    solver = rise.IncrementalSolver(method="rise", preset="bundle_adjustment", local_cameras=3)
    assert solver.update().local_step is False  # nothing to step on yet: no local set.
