"""``boresight solve`` end to end, through main(): frames, star lists, JSON, exit codes."""

import json

import numpy as np

from boresight.cli import main
from boresight.frames.simulate import read_truth


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_solve_a_simulated_frame_prints_the_json_of_the_mission(tmp_path, capsys):
    image = tmp_path / "frame.fits"
    run(capsys, "simulate", "-o", image, "--ra-deg", 84.0, "--dec-deg", -3.0, "--roll-deg", 20,
        "--focal-length-px", 5100, "--seed", 2)
    truth = read_truth(tmp_path / "frame.truth.json")
    code, out, _ = run(capsys, "solve", image, "--focal-length-px", 5100, "--json",
                       "--plot", tmp_path / "solve.png")
    result = json.loads(out)
    assert code == 0 and result["status"] == "solved"
    for key in ("ra_deg", "dec_deg", "roll_deg", "camera_from_icrs", "focal_length_px",
                "principal_point_px", "parity", "fov_deg", "matched", "stats", "rmse_px",
                "delta_x_px", "false_match_probability", "matches", "timing_ms"):
        assert key in result
    ra, dec, roll = np.degrees(truth.pointing_rad())
    assert abs(result["ra_deg"] - ra) * 3600 * np.cos(np.radians(dec)) < 1.0  # arcsec
    assert abs(result["dec_deg"] - dec) * 3600 < 1.0
    assert abs((result["roll_deg"] - roll + 180) % 360 - 180) * 3600 < 60.0
    assert set(result["matches"][0]) == {"star", "x", "y", "source_id", "ra_deg", "dec_deg",
                                         "mag", "residual_px"}
    assert (tmp_path / "solve.png").stat().st_size > 10_000


def test_solve_with_the_single_pass_detection(tmp_path, capsys):
    image = tmp_path / "frame.fits"
    run(capsys, "simulate", "-o", image, "--ra-deg", 200.0, "--dec-deg", 50.0,
        "--focal-length-px", 5100, "--seed", 5)
    truth = read_truth(tmp_path / "frame.truth.json")
    code, out, _ = run(capsys, "solve", image, "--focal-length-px", 5100, "--fast", "--json")
    result = json.loads(out)
    ra, dec, _ = np.degrees(truth.pointing_rad())
    assert code == 0 and result["status"] == "solved"
    assert abs(result["ra_deg"] - ra) * 3600 * np.cos(np.radians(dec)) < 2.0  # arcsec
    assert abs(result["dec_deg"] - dec) * 3600 < 2.0


def test_solve_in_the_papers_order(tmp_path, capsys):
    """--paper-order: the triples by brightness and the whole bright list at once, as the
    paper has them; the same attitude as the default order, at least as many
    candidates examined."""
    image = tmp_path / "frame.fits"
    run(capsys, "simulate", "-o", image, "--ra-deg", 300.0, "--dec-deg", -20.0,
        "--focal-length-px", 5100, "--seed", 6)
    results = {}
    for flag in ((), ("--paper-order",)):
        code, out, _ = run(capsys, "solve", image, "--focal-length-px", 5100, "--json", *flag)
        results[flag] = json.loads(out)
        assert code == 0 and results[flag]["status"] == "solved"
    default, paper = results[()], results[("--paper-order",)]
    assert abs(default["ra_deg"] - paper["ra_deg"]) * 3600 < 0.01  # arcsec
    assert abs(default["dec_deg"] - paper["dec_deg"]) * 3600 < 0.01
    assert paper["candidates"] >= default["candidates"]


def test_solve_a_star_list_and_several_frames(tmp_path, capsys):
    paths = []
    for seed, ra in ((1, 10.0), (2, 200.0)):
        image = tmp_path / f"f{seed}.fits"
        run(capsys, "simulate", "-o", image, "--ra-deg", ra, "--dec-deg", 40, "--seed", seed,
            "--focal-length-px", 4000)
        paths.append(image)
    code, out, err = run(capsys, "solve", *paths, "--focal-length-px", 4000)
    lines = [json.loads(line) for line in out.splitlines()]
    assert code == 0 and [line["status"] for line in lines] == ["solved", "solved"]
    assert "2/2 frames" in err
    truth = read_truth(tmp_path / "f1.truth.json")
    star_list = tmp_path / "stars.csv"
    inside = truth.stars.is_inside & (truth.stars.g_mag < 8.5)
    rows = ["x,y,brightness"] + [f"{x},{y},{-m}" for x, y, m in zip(
        truth.stars.x[inside], truth.stars.y[inside], truth.stars.g_mag[inside], strict=True)]
    star_list.write_text("\n".join(rows) + "\n")
    code, out, _ = run(capsys, "solve", "--stars", star_list, "--width", 1024, "--height", 768,
                       "--focal-length-px", 4000, "--json")
    assert code == 0 and json.loads(out)["status"] == "solved"
    solved = json.loads(out)
    # The same stars held to a threshold below their own probability: not a solution,
    # and the summary says its candidate is one to check, not chance.
    threshold = solved["false_match_probability"] / 10
    code, out, _ = run(capsys, "solve", "--stars", star_list, "--width", 1024, "--height", 768,
                       "--focal-length-px", 4000, "--false-match-threshold", threshold)
    assert code == 1 and "not solved (no_match)" in out
    assert "chance rarely matches as well" in out and "chance explains it" not in out
    assert f"RA {solved['ra_deg']:.3f}° Dec {solved['dec_deg']:+.3f}°" in out


def test_solve_exit_codes_for_no_match_and_bad_input(tmp_path, capsys):
    rng = np.random.default_rng(0)
    dots = tmp_path / "dots.csv"
    dots.write_text("x,y\n" + "\n".join(f"{x},{y}" for x, y in rng.uniform(0, 700, (25, 2))))
    code, out, _ = run(capsys, "solve", "--stars", dots, "--width", 1024, "--height", 768,
                       "--focal-length-px", 11000, "--json")
    result = json.loads(out)
    assert code == 1 and result["status"] == "no_match"
    if "best_candidate" in result:  # what the dots looked most like, and how unlike a match
        assert result["best_candidate"]["false_match_probability"] > 1e-6
    code, out, _ = run(capsys, "solve", "--stars", dots, "--width", 1024, "--height", 768,
                       "--focal-length-px", 11000)
    assert code == 1 and "not solved (no_match)" in out
    code, _, err = run(capsys, "solve", "--stars", dots, "--focal-length-px", 5000)
    assert code == 2 and "--width" in err
    code, _, err = run(capsys, "solve", "--stars", dots, "--width", 1024, "--height", 768,
                       "--focal-length-px", 11000, "--focal-length-tolerance", 0.5)
    assert code == 2 and "focal_length_tolerance=0.5" in err and "0.005 for 0.5 %" in err
    code, _, err = run(capsys, "solve", "--focal-length-px", 5000)
    assert code == 2 and "FRAME" in err
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    code, _, err = run(capsys, "solve", "--stars", bad, "--width", 10, "--height", 10,
                       "--focal-length-px", 5000)
    assert code == 2 and "columns x and y" in err
    code, _, err = run(capsys, "solve", "--stars", dots, "--width", 10, "--height", 10,
                       "--focal-length-px", -5)
    assert code == 2 and "positive" in err
    for plot, word in ((tmp_path / "no" / "solved.png", "does not exist; create it first"),
                       (tmp_path / "solved.csv", "cannot draw a picture as '.csv'")):
        code, out, err = run(capsys, "solve", "--stars", dots, "--width", 1024, "--height", 768,
                             "--focal-length-px", 11000, "--plot", plot)
        assert code == 2 and word in err and not out, plot  # refused before the solve


def test_a_batch_goes_on_past_a_frame_it_cannot_read(tmp_path, capsys):
    """Many frames: one JSON line each, in order; an unreadable one gets status
    "bad_input" with the reason, the others are still solved, and the exit code is 2."""
    frames = []
    for seed, (ra, dec) in enumerate([(84.0, -3.0), (230.0, 40.0)]):
        image = tmp_path / f"frame{seed}.fits"
        run(capsys, "simulate", "-o", image, "--ra-deg", ra, "--dec-deg", dec,
            "--focal-length-px", 5100, "--seed", seed)
        frames.append(image)
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"not an image")
    code, out, err = run(capsys, "solve", frames[0], broken, frames[1], "--focal-length-px",
                         5100)
    lines = [json.loads(line) for line in out.splitlines()]
    assert code == 2 and [line["status"] for line in lines] == ["solved", "bad_input", "solved"]
    assert lines[1]["input"] == str(broken) and "not a readable image" in lines[1]["error"]
    assert "1 of 3 frames could not be read" in err
    for line, image in zip((lines[0], lines[2]), frames, strict=True):
        ra, dec, _ = np.degrees(read_truth(image.with_suffix(".truth.json")).pointing_rad())
        assert abs(line["dec_deg"] - dec) * 3600 < 1.0  # arcsec
        assert abs((line["ra_deg"] - ra + 180) % 360 - 180) * 3600 * np.cos(np.radians(dec)) < 1
