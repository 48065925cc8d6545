"""The headless command line: `workbench cases` and `workbench optimise`."""

import json
import subprocess
import sys

import numpy as np
import trimesh


def run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "workbench", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=cwd,
    )


def test_cases_lists_every_case():
    proc = run("cases")
    assert proc.returncode == 0, proc.stderr
    for name in ("hpv_fairing", "wing_fuselage", "bulb_keel", "sphere"):
        assert name in proc.stdout


def test_optimise_writes_the_run_and_the_full_body(tmp_path):
    out, stl = tmp_path / "out.json", tmp_path / "out.stl"
    proc = run(
        "optimise",
        "hpv_fairing",
        "--bias",
        "-0.2",
        "--max-iter",
        "3",
        "--json",
        out,
        "--export",
        stl,
        "--quiet",
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    assert report["case"] == "hpv_fairing" and report["params"]["bias"] == -0.2
    # restart protocol: 0 start, 1 phase 1 (live parameters), 2 the original shape again
    # (frozen), 3 phase 2's step: three iterates after the start, as --max-iter asks
    assert [it["iter"] for it in report["iterations"]] == [0, 1, 2, 3]
    assert [it["phase"] for it in report["iterations"]] == ["free", "free", "frozen", "frozen"]
    final = report["final"]
    assert set(final) >= {"F0", "F", "G_M0", "G_M", "G_M_live", "converged", "message", "n_iter", "wall_s"}
    assert final["protocol"] == "restart" and len(final["frozen_params"]) == 1
    assert "with the frozen Stratford parameters" in proc.stdout and "with its own" in proc.stdout
    assert final["F0"] == report["iterations"][0]["F"] and len(report["k"]) == 84
    body = trimesh.load(stl)
    # the exported body is the full fairing: symmetric images unfolded across y = 0 (the
    # ground plane z = 0 is the road, its image is not part of the body)
    assert body.bounds[0][1] < -0.2 and body.bounds[1][1] > 0.2
    assert np.isclose(-body.bounds[0][1], body.bounds[1][1], rtol=1e-6)


def test_optimise_reports_the_corner_the_taper_leaves_out_and_takes_the_dissertation_set_up(tmp_path):
    """The keel's default run prints and stores the G next to its trailing edge and junctions
    (above G_crit 0.39 at 4° on the original, where G_M is below); in the dissertation's set-up
    (``--gradient linear --param stratford_edges=full``) nothing is left out to report."""
    out = tmp_path / "keel.json"
    proc = run("optimise", "bulb_keel", "--max-iter", "1", "--json", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    final = json.loads(out.read_text())["final"]
    edges0 = final["G_edges0_per_angle"]
    g_m0 = json.loads(out.read_text())["iterations"][0]["G_M_per_angle"]
    assert len(edges0) == 2 and edges0[1] > 0.39 > max(g_m0)
    assert "next to trailing edges and junctions" in proc.stdout
    # the flag is the final shape's: one step already lowers it
    assert ("above G_crit" in proc.stdout) == (max(final["G_edges_per_angle"]) > 0.39)
    full = tmp_path / "keel_full.json"
    proc = run(
        "optimise", "bulb_keel", "--max-iter", "1", "--gradient", "linear",
        "--param", "stratford_edges=full", "--json", full, "--quiet",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    report = json.loads(full.read_text())
    assert report["final"]["G_edges0_per_angle"] is None
    assert report["params"]["gradient"] == "linear"
    assert report["params"]["stratford_edges"] == "full"
    assert "next to trailing edges" not in proc.stdout


def test_bad_input_gives_one_line_and_exit_2(tmp_path):
    for args in (
        ["optimise", "bulb_keel", "--param", "stratford_edges=sideways"],
        ["optimise", "bulb_keel", "--param", "no_such_param=1"],
        ["optimise", "bulb_keel", "--gradient", "spline"],
        ["optimise", "nope"],
        ["optimise", "sphere"],
        ["optimise", "hpv_fairing", "--weight", "0.5"],
        ["optimise", "hpv_fairing", "--export", tmp_path / "x.step"],
        ["optimise", "hpv_fairing", "--start", "indented"],  # the wing's start shape only
    ):
        proc = run(*args)
        assert proc.returncode == 2, (args, proc.stderr)
        assert proc.stderr.startswith("error:") and "Traceback" not in proc.stderr


def test_help_is_complete():
    """Issue 16 bug 8: `workbench --help` stopped mid-sentence ("… list the cases, or")."""
    proc = run("--help")
    assert proc.returncode == 0, proc.stderr
    text = " ".join(proc.stdout.split())
    assert "list the cases, or run an optimisation headless." in text
    for command in ("serve", "cases", "optimise"):
        assert command in text
    assert "exits with status 2." in text


def test_optimise_with_a_drag_weight_takes_the_exact_gradient(tmp_path):
    """--drag-weight adds the drag term (its gradient by default the exact one along frozen
    strips); the run ends and reports the estimate before and after."""
    out = tmp_path / "out.json"
    coarse = ("--param", "n_streamwise=24", "--param", "n_girth=10", "--param", "n_control_u=4")
    proc = run(
        "optimise", "hpv_fairing", *coarse, "--param", "n_control_v=3", "--drag-weight", "1",
        "--max-iter", "6", "--json", out, "--quiet",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    assert len(report["k"]) == 12 and 1 <= report["final"]["n_iter"] <= 6
    assert report["drag"] and "CD" in proc.stdout
    bad = run(
        "optimise", "hpv_fairing", "--drag-weight", "1", "--drag-gradient", "complex", "--max-iter", "1"
    )
    assert bad.returncode == 2 and "--drag-gradient" in bad.stderr
