"""momba pick / play / export and the interactive front, on the shared trained run."""

import json
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import momba
from momba.cli import main
from momba.deploy.html import front_html
from momba.deploy.pick import pick
from momba.policy import load_policy, read_front


def _stored_front(run_dir):
    files = sorted((run_dir / "fronts").glob("step_*.npz"))
    with np.load(files[-1]) as data:
        return {k: data[k] for k in data.files}


# ------------------------------------------------------------------------------------ pick
def test_pick_by_weights_is_the_argmax_of_the_utility(trained_run, capsys):
    raw = _stored_front(trained_run)
    w = np.array([0.3, 0.7])
    by_hand = int(np.argmax(raw["returns"] @ w))
    assert main(["pick", str(trained_run), "--weights", "0.3,0.7", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["index"] == by_hand
    np.testing.assert_allclose(out["preference"], raw["preferences"][by_hand])
    np.testing.assert_allclose(out["mean"], raw["returns"][by_hand])
    np.testing.assert_allclose(out["std"], raw["episode_returns"][by_hand].std(axis=0))
    assert out["utility"] == pytest.approx(float(raw["returns"][by_hand] @ w))
    assert out["objectives"] == ["forward", "jump"] and out["step"] == 120
    # every other weighting of the simplex, too
    front = read_front(trained_run, ("forward", "jump"))
    for a in np.linspace(0, 1, 11):
        u = np.array([a, 1 - a])
        assert pick(front, weights=u).index == int(np.argmax(raw["returns"] @ u))


def test_pick_maximize_under_constraints(trained_run, capsys):
    raw = _stored_front(trained_run)
    r = raw["returns"]
    bound = float(np.median(r[:, 1]))
    ok = np.flatnonzero(r[:, 1] >= bound)
    by_hand = int(ok[np.argmax(r[ok, 0])])
    code = main(["pick", str(trained_run), "--maximize", "forward", "--at-least", f"jump={bound}"])
    assert code == 0
    text = capsys.readouterr().out
    assert f"(front point {by_hand}," in text and "forward" in text and "jump" in text
    front = read_front(trained_run, ("forward", "jump"))
    by_index = pick(front, maximize="0", at_least=[("1", bound)])
    assert by_index.index == by_hand
    assert pick(front, maximize="jump").index == int(np.argmax(r[:, 1]))


def test_pick_errors_are_one_line(trained_run, capsys):
    best = float(_stored_front(trained_run)["returns"][:, 1].max())
    code = main(["pick", str(trained_run), "--maximize", "forward", "--at-least", "jump=1e6"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err
    assert "jump=1e+06 is unsatisfiable" in err and f"{best:.6g}" in err
    assert main(["pick", str(trained_run), "--maximize", "height"]) == 2
    assert "allowed: forward, jump or an index 0..1" in capsys.readouterr().err
    assert main(["pick", str(trained_run), "--weights", "0.5"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "momba: error: --weights 0.5 has 1 weight(s); allowed: 2 comma-separated non-negative "
        "numbers, one per objective (forward, jump), e.g. 0.5,0.5 (scaled to sum to 1)"
    )
    assert main(["pick", str(trained_run), "--weights", "0,0"]) == 2
    assert "--weights 0,0 is invalid; allowed: 2 comma-separated" in capsys.readouterr().err
    assert main(["pick", str(trained_run), "--maximize", "0", "--at-least", "jump=1"] + [
        "--at-least", "1=-5"
    ]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert "--at-least jump=-5 repeats jump (already jump=1); allowed: one bound" in err


def test_pick_scales_weights_to_sum_to_1_and_says_so(trained_run, capsys):
    raw = _stored_front(trained_run)
    assert main(["pick", str(trained_run), "--weights", "0.5,0.6", "--json"]) == 0
    captured = capsys.readouterr()
    assert "--weights 0.5,0.6 scaled to sum to 1: 0.4545,0.5455" in captured.err
    out = json.loads(captured.out)
    np.testing.assert_allclose(out["rule"]["weights"], [5 / 11, 6 / 11])
    assert out["index"] == int(np.argmax(raw["returns"] @ [0.5, 0.6]))
    assert main(["pick", str(trained_run), "--weights", "0.3,0.7"]) == 0
    assert "scaled" not in capsys.readouterr().err  # already on the simplex: no echo


def test_pick_from_a_re_evaluation_and_warn_of_an_old_front(trained_run, tmp_path, capsys):
    import shutil as sh

    run = tmp_path / "run"
    sh.copytree(trained_run, run)
    raw = _stored_front(run)
    other = dict(raw, returns=raw["returns"][::-1].copy())  # a front whose argmax differs
    (run / "evaluations").mkdir()
    np.savez(run / "evaluations" / "step_000000120-p5-e2-s0.npz", **other)
    assert main(["pick", str(run), "--maximize", "forward", "--json"]) == 0
    captured = capsys.readouterr()
    assert "--from evaluations/step_000000120-p5-e2-s0.npz" in captured.err  # the hint
    first = json.loads(captured.out)["index"]
    args = ["pick", str(run), "--maximize", "forward", "--json"]
    assert main([*args, "--from", "evaluations/step_000000120-p5-e2-s0.npz"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["index"] == 4 - first and captured.err == ""
    assert main([*args, "--from", "nope.npz"]) == 2
    err = capsys.readouterr().err
    assert "--from nope.npz is not an evaluation of" in err
    assert "allowed: evaluations/step_000000120-p5-e2-s0.npz" in err
    (run / "fronts" / "step_000000120.npz").rename(run / "fronts" / "step_000000060.npz")
    assert main(["pick", str(run), "--weights", "1,0"]) == 0
    assert (
        "warning: the front is of step 60 but the checkpoint that play and export load is of "
        "step 120"
    ) in capsys.readouterr().err


def test_a_missing_run_folder_does_not_exist(tmp_path, capsys):
    for command in (["pick", "--weights", "1,1"], ["play", "--pref", "1,1"]):
        assert main([command[0], str(tmp_path / "nope"), *command[1:]]) == 2
        assert f"{tmp_path / 'nope'} does not exist" in capsys.readouterr().err


# ------------------------------------------------------------------------------------ html
def _array(value) -> np.ndarray:
    """A plotly JSON array: a list, or a typed array ``{"dtype": "f8", "bdata": base64}``."""
    if isinstance(value, dict):
        import base64

        return np.frombuffer(base64.b64decode(value["bdata"]), dtype=value["dtype"])
    return np.asarray(value)


def test_pick_html_is_a_self_contained_interactive_scatter(trained_run, tmp_path, capsys):
    page = tmp_path / "front.html"
    main(["pick", str(trained_run), "--weights", "0.5,0.5", "--html", str(page)])
    capsys.readouterr()
    html = page.read_text()
    assert html.lstrip().lower().startswith("<!doctype html>") and "Plotly.newPlot(" in html
    assert "<script src=" not in html  # plotly.js is embedded, nothing is fetched
    assert "plotly.js v" in html and len(html) > 1_000_000  # the bundle itself
    call = html.split("Plotly.newPlot(", 1)[1]
    figure, _ = json.JSONDecoder().raw_decode(call[call.index("[") :])
    raw = _stored_front(trained_run)
    points = figure[0]
    assert points["type"] == "scatter" and len(points["text"]) == 5
    np.testing.assert_allclose(_array(points["x"]), raw["returns"][:, 0])
    np.testing.assert_allclose(_array(points["y"]), raw["returns"][:, 1])
    hover = points["text"][1]
    std = raw["episode_returns"][1].std(axis=0)
    assert hover.startswith("preference (0.250, 0.750)")
    assert f"forward: {raw['returns'][1, 0]:.4g} ± {std[0]:.3g}" in hover
    assert figure[1]["name"] == "chosen" and len(_array(figure[1]["x"])) == 1


def test_the_front_page_gives_each_points_play_command_and_marks_dominated_ones(
    trained_run, tmp_path, capsys
):
    page = tmp_path / "front.html"
    assert main(["pick", str(trained_run), "--weights", "0.5,0.5", "--html", str(page)]) == 0
    capsys.readouterr()
    html = page.read_text()
    call = html.split("Plotly.newPlot(", 1)[1]
    figure, _ = json.JSONDecoder().raw_decode(call[call.index("[") :])
    raw = _stored_front(trained_run)
    r = raw["returns"]
    by_hand = [
        bool(any((r[j] >= r[i]).all() and (r[j] > r[i]).any() for j in range(len(r))))
        for i in range(len(r))
    ]
    points = figure[0]
    assert points["marker"]["symbol"] == ["circle-open" if x else "circle" for x in by_hand]
    for i, w in enumerate(raw["preferences"]):
        command = f"momba play {trained_run} --pref " + ",".join(f"{x:.6g}" for x in w)
        assert points["customdata"][i] == command
        assert points["text"][i].endswith(command)  # in the hover text too
        assert f"<code>{command}</code>" in html  # and in the table, to copy
        assert ("dominated by another" in points["text"][i]) == by_hand[i]
    assert "plotly_click" in html and 'id="momba-command"' in html
    assert "document.getElementById('momba-front')" in html  # the click script found the plot
    # the command plays the point: its first episode's return is the evaluation's
    pref = points["customdata"][2].split("--pref ")[1]
    seed = 3 + 2 * 2  # the run's seed + row * episodes: the evaluator's reset seed
    args = ["play", str(trained_run), "--pref", pref, "--episodes", "1", "--seed", str(seed)]
    assert main(args) == 0
    forward = float(capsys.readouterr().out.split("forward ")[1].split(",")[0])
    assert forward == pytest.approx(raw["episode_returns"][2, 0, 0], rel=1e-5)


def test_three_objectives_are_coloured_by_the_whole_preference():
    from momba.deploy.html import preference_colors

    prefs = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [1 / 3, 1 / 3, 1 / 3], [0.5, 0.5, 0]])
    assert preference_colors(prefs) == [
        "rgb(255,0,0)", "rgb(0,255,0)", "rgb(0,0,255)", "rgb(255,255,255)", "rgb(255,255,0)"
    ]  # fmt: skip
    returns = prefs * [100.0, 50.0, 10.0]
    html = front_html(prefs, returns, np.ones_like(returns), ["forward", "jump", "energy"], "t")
    call = html.split("Plotly.newPlot(", 1)[1]
    figure, _ = json.JSONDecoder().raw_decode(call[call.index("[") :])
    assert figure[0]["marker"]["color"] == preference_colors(prefs)
    assert "red = weight on forward, green = weight on jump, blue = weight on energy" in html


@pytest.mark.skipif(
    not shutil.which("chromium-headless-shell"), reason="no headless Chromium (Debian package)"
)
def test_the_page_renders_in_headless_chromium(trained_run, tmp_path, capsys):
    page = tmp_path / "front.html"
    main(["pick", str(trained_run), "--weights", "0.5,0.5", "--html", str(page)])
    capsys.readouterr()
    browser = ["chromium-headless-shell", "--no-sandbox", "--disable-gpu"]
    dom = subprocess.run(
        [*browser, "--virtual-time-budget=5000", "--dump-dom", page.as_uri()],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout
    assert dom.count('class="point"') == 5 + 1  # every front point and the chosen one, drawn
    assert ">forward<" in dom and ">jump<" in dom  # axis titles


def test_three_objectives_are_a_3d_scatter():
    from momba.evaluation import equally_spaced_preferences

    prefs = equally_spaced_preferences(3, 10)
    returns = prefs * [100.0, 50.0, -10.0]
    html = front_html(prefs, returns, np.ones_like(returns), ["forward", "jump", "energy"], "t")
    call = html.split("Plotly.newPlot(", 1)[1]
    data = call[call.index("[") :]
    figure, end = json.JSONDecoder().raw_decode(data)
    rest = data[end:]
    layout, _ = json.JSONDecoder().raw_decode(rest[rest.index("{") :])
    points = figure[0]
    assert points["type"] == "scatter3d"  # what the page shows, not how plotly escapes it
    assert layout["scene"]["zaxis"]["title"]["text"] == "energy"
    corner = int(np.flatnonzero(prefs[:, 2] == 1.0)[0])
    assert "energy: -10 ± 1" in points["text"][corner]
    zero = int(np.flatnonzero(prefs[:, 2] == 0.0)[0])
    assert "energy: 0 ± 1" in points["text"][zero]  # not "-0"
    assert not any(": -0 ±" in t for t in points["text"])


# ------------------------------------------------------------------------------------ play
def test_play_returns_are_the_evaluations_and_video_does_not_change_them(trained_run, tmp_path):
    from momba.deploy.play import play

    policy = load_policy(trained_run)
    front = policy.front()
    i, k = 3, front.episode_returns.shape[1]
    seed = policy.config.seed + i * k  # the evaluator's reset seed of preference i's episodes
    plain = play(policy, front.preferences[i], episodes=k, seed=seed)
    for e, episode in enumerate(plain):
        # equal up to float32 rounding: the evaluator acts on a batch, play on one observation
        np.testing.assert_allclose(episode.returns, front.episode_returns[i, e], rtol=1e-5)
    video = tmp_path / "clip.mp4"
    filmed = play(policy, front.preferences[i], episodes=k, seed=seed, video=video, size=(64, 48))
    for a, b in zip(plain, filmed, strict=True):
        np.testing.assert_array_equal(a.returns, b.returns)
        assert a.length == b.length == b.frames
    assert video.stat().st_size > 0


@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")  # imageio reads through ffmpeg
def test_a_20_frame_video_has_20_frames_of_the_requested_size(trained_run, tmp_path, capsys):
    import imageio.v3 as iio

    video = tmp_path / "clip.mp4"
    args = ["play", str(trained_run), "--pref", "0.3,0.7", "--episodes", "2", "--max-steps", "10"]
    assert main([*args, "--seed", "1", "--video", str(video), "--size", "96x64"]) == 0
    out = capsys.readouterr().out
    assert out.count("preference (0.3, 0.7)") == 2 and "video:" in out
    frames = iio.imread(video)
    assert frames.shape == (20, 64, 96, 3)
    assert frames.std() > 1.0  # a rendered scene, not a blank image
    gif = tmp_path / "clip.gif"
    assert main(["play", str(trained_run), "--pref", "1,0", "--episodes", "1"] + [
        "--max-steps", "5", "--video", str(gif), "--size", "48x32"
    ]) == 0  # fmt: skip
    assert iio.imread(gif).shape == (5, 32, 48, 3)


def test_play_along_the_front(trained_run, capsys):
    assert main(["play", str(trained_run), "--along-front", "3", "--episodes", "1"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split("  ")[0] for line in lines] == [
        "preference (0, 1)",
        "preference (0.5, 0.5)",
        "preference (1, 0)",
    ]


# ---------------------------------------------------------------------------------- export
@pytest.mark.slow  # an end-to-end training or an export: the slow tier
def test_onnx_export_matches_jax_and_runs_without_jax(trained_run, tmp_path, capsys):
    from momba.deploy.export import random_inputs

    out = tmp_path / "policy.onnx"
    assert main(["export", str(trained_run), "--out", str(out)]) == 0
    line = capsys.readouterr().out
    assert "over 1000 random inputs" in line and "(allowed 1e-05)" in line
    diff = float(line.split("random inputs: ")[1].split(" ")[0])
    assert diff <= 1e-5
    policy = load_policy(trained_run)
    obs, prefs = random_inputs(policy, 257, seed=3)
    np.savez(tmp_path / "inputs.npz", obs=obs, preference=prefs)
    script = textwrap.dedent(
        f"""
        import sys
        import numpy as np
        import onnxruntime as ort
        session = ort.InferenceSession({str(out)!r}, providers=["CPUExecutionProvider"])
        names = [i.name for i in session.get_inputs()], [o.name for o in session.get_outputs()]
        assert names == (["obs", "preference"], ["action"]), names
        data = np.load({str(tmp_path / "inputs.npz")!r})
        action = session.run(["action"], {{"obs": data["obs"], "preference": data["preference"]}})
        np.save({str(tmp_path / "action.npy")!r}, action[0])
        meta = session.get_modelmeta().custom_metadata_map  # what a C++/JS user reads too
        with open({str(tmp_path / "meta.json")!r}, "w") as f:
            json.dump(meta, f)
        assert "jax" not in sys.modules and "momba" not in sys.modules
        """
    )
    subprocess.run([sys.executable, "-c", "import json\n" + script], check=True, cwd=tmp_path)
    action = np.load(tmp_path / "action.npy")
    assert action.shape == (257, 3)
    np.testing.assert_allclose(action, policy.act(obs, prefs), rtol=0, atol=1e-5)
    # self-describing: metadata_props and the policy card beside the file
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert meta["momba.env_id"] == "momba/Hopper-v4"
    assert json.loads(meta["momba.objectives"]) == ["forward", "jump"]
    assert json.loads(meta["momba.obs_dim"]) == 11 and json.loads(meta["momba.action_dim"]) == 3
    assert json.loads(meta["momba.action_high"]) == [2.0, 2.0, 4.0]
    assert json.loads(meta["momba.preference_dim"]) == 2
    assert json.loads(meta["momba.training_step"]) == 120
    assert meta["momba.config_digest"] == policy.config.digest()
    assert "no check, no renormalisation" in meta["momba.preference"]
    assert meta["momba.momba_version"] == momba.__version__
    card = json.loads((tmp_path / "policy.json").read_text())
    assert "policy card " + str(tmp_path / "policy.json") in line
    raw = _stored_front(trained_run)
    assert card["env_id"] == "momba/Hopper-v4" and card["front"]["step"] == 120
    assert card["front"]["episodes"] == 2 and len(card["front"]["points"]) == 5
    point = card["front"]["points"][3]
    np.testing.assert_allclose(point["preference"], raw["preferences"][3])
    np.testing.assert_allclose(point["mean"], raw["returns"][3])
    np.testing.assert_allclose(point["std"], raw["episode_returns"][3].std(axis=0))


def test_unwritable_outputs_are_refused_before_any_work(trained_run, tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    bad = blocker / "sub" / "p.onnx"
    assert main(["export", str(trained_run), "--out", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        f"momba: error: --out {bad} cannot be written: {blocker} is a file, not a folder; "
        "allowed: a file path under a writable folder"
    )
    assert main(["export", str(trained_run), "--out", str(tmp_path)]) == 2
    assert f"--out {tmp_path} is a folder; allowed: a writable file path" in (
        capsys.readouterr().err
    )


def test_report_writes_an_interactive_front(trained_run, tmp_path):
    import shutil as sh

    from momba.report.page import write_report

    root = tmp_path / "results"
    sh.copytree(trained_run, root / "momba-s3")
    page = write_report(root, tmp_path / "report", reps=50)
    html_file = page.parent / "figures" / "fronts_momba_Hopper-v4.html"
    assert "(figures/fronts_momba_Hopper-v4.html)" in page.read_text()
    html = html_file.read_text()
    assert "<script src=" not in html and "plotly.js v" in html
    call = html.split("Plotly.newPlot(", 1)[1]
    figure, _ = json.JSONDecoder().raw_decode(call[call.index("[") :])
    raw = _stored_front(trained_run)
    assert [t["name"] for t in figure] == ["momba seed 3"]
    np.testing.assert_allclose(_array(figure[0]["y"]), raw["returns"][:, 1])
    assert figure[0]["text"][0].startswith("preference (0.000, 1.000)<br>forward: ")
    again = write_report(root, tmp_path / "report", reps=50)  # rewriting gives the same page
    assert (again.parent / "figures" / "fronts_momba_Hopper-v4.html").read_text() == html


def test_a_missing_extra_is_a_one_line_install_hint(trained_run, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "jax2onnx", None)  # as if momba[deploy] were not installed
    assert main(["export", str(trained_run), "--out", str(tmp_path / "p.onnx")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith(
        'install it with: pip install -e ".[deploy]" in the momba checkout (missing module: '
        "jax2onnx)"
    )
    assert "\n" not in err and not (tmp_path / "p.onnx").exists()
    monkeypatch.setitem(sys.modules, "imageio", None)
    monkeypatch.setitem(sys.modules, "imageio.v2", None)
    video = ["--video", str(tmp_path / "v.mp4"), "--max-steps", "2", "--episodes", "1"]
    assert main(["play", str(trained_run), "--pref", "0.5,0.5", *video]) == 2
    assert 'pip install -e ".[video]"' in capsys.readouterr().err


@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")
def test_a_video_larger_than_mujocos_default_buffer(trained_run, tmp_path, capsys):
    import imageio.v3 as iio

    video = tmp_path / "big.mp4"  # 700x500 > MuJoCo's default 640x480 offscreen buffer
    args = ["play", str(trained_run), "--pref", "1,0", "--episodes", "1", "--max-steps", "1"]
    assert main([*args, "--video", str(video), "--size", "700x500"]) == 0
    assert f"video: {video} (1 frames, 700x500)" in capsys.readouterr().out
    assert iio.imread(video).shape == (1, 500, 700, 3)


def test_video_paths_are_checked_first_and_the_fallback_is_named(
    trained_run, tmp_path, monkeypatch, capsys
):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    args = ["play", str(trained_run), "--pref", "1,0", "--episodes", "1", "--max-steps", "2"]
    assert main([*args, "--video", str(blocker / "v.mp4")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"momba: error: --video {blocker / 'v.mp4'} cannot be written")
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # as without imageio-ffmpeg
    assert main([*args, "--video", str(tmp_path / "h3.mp4"), "--size", "32x32"]) == 0
    captured = capsys.readouterr()
    assert f"video: {tmp_path / 'h3.gif'} (2 frames, 32x32)" in captured.out
    assert 'pip install -e ".[video]"' in captured.err
    assert (tmp_path / "h3.gif").stat().st_size > 0 and not (tmp_path / "h3.mp4").exists()


def test_a_render_error_names_its_cause():
    from momba.deploy.play import _render_error

    gl = str(_render_error(RuntimeError("gladLoadGL error: failed to create EGL context")))
    assert "apt-get install libegl1" in gl
    other = str(_render_error(ValueError("frame buffer too small")))
    assert other == "rendering the env failed: ValueError: frame buffer too small"
