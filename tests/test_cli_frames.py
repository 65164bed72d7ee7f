"""``boresight simulate``, ``detect`` and ``defects build`` end to end, through main()."""

import json

import numpy as np
from PIL import Image

from boresight.cli import main
from boresight.frames.simulate import read_truth


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_simulate_then_detect_recovers_the_truth(tmp_path, capsys):
    image = tmp_path / "frame.fits"
    code, out, _ = run(capsys, "simulate", "-o", image, "--json", "--seed", 3)
    assert code == 0 and json.loads(out)
    truth = read_truth(tmp_path / "frame.truth.json")
    code, out, _ = run(capsys, "detect", image, "--json")
    result = json.loads(out)
    assert code == 0 and result["count"] == len(result["stars"]) > 20
    stars = result["stars"]
    brightness = [s["brightness"] for s in stars]
    assert brightness == sorted(brightness, reverse=True)
    # The brightest unsaturated detections sit on truth stars (a blend may not).
    tx, ty = truth.stars.x, truth.stars.y
    bright = [s for s in stars if not s["is_saturated"]][:20]
    offsets = [np.hypot(tx - s["x"], ty - s["y"]).min() for s in bright]
    assert np.median(offsets) < 0.05


def test_fast_detect_finds_the_same_bright_stars(tmp_path, capsys):
    image = tmp_path / "frame.fits"
    run(capsys, "simulate", "-o", image, "--seed", 4)
    truth = read_truth(tmp_path / "frame.truth.json")
    code, out, _ = run(capsys, "detect", image, "--fast", "--json", "--max-stars", 20)
    result = json.loads(out)
    assert code == 0 and result["count"] == 20
    bright = [s for s in result["stars"] if not s["is_saturated"]]
    offsets = [np.hypot(truth.stars.x - s["x"], truth.stars.y - s["y"]).min() for s in bright]
    assert np.median(offsets) < 0.1
    code, _, err = run(capsys, "detect", image, "--fast", "--psf-sigma-px", 1.2)
    assert code == 2 and "--psf-sigma-px" in err


def test_detect_csv_and_plot(tmp_path, capsys):
    image = tmp_path / "frame.png"
    run(capsys, "simulate", "-o", image, "--bit-depth", 16)
    plot = tmp_path / "stars.png"
    code, out, err = run(capsys, "detect", image, "--csv", "--max-stars", 5, "--plot", plot)
    lines = out.strip().splitlines()
    assert code == 0
    assert lines[0] == "x,y,brightness,peak,size_px,is_saturated,snr,background"
    assert len(lines) == 6
    with Image.open(plot) as picture:
        assert picture.size[0] > 500
    assert "wrote" in err


def test_defects_build_then_detect_with_the_map(tmp_path, capsys):
    frames = []
    for k, (ra, dec) in enumerate([(40, 10), (120, -30), (200, 50)]):
        path = tmp_path / f"f{k}.fits"
        run(capsys, "simulate", "-o", path, "--ra-deg", ra, "--dec-deg", dec,
            "--hot-pixels-per-mp", 500, "--seed", k, "--sensor-seed", 9)
        frames.append(path)
    defects = tmp_path / "defects.fits"
    code, out, _ = run(capsys, "defects", "build", *frames, "-o", defects, "--json")
    summary = json.loads(out)
    injected = read_truth(tmp_path / "f0.truth.json").defects
    assert code == 0 and defects.exists()
    assert summary["hot_pixels"] >= 0.95 * len(injected.hot_x)
    assert summary["hot_pixels"] <= 1.05 * len(injected.hot_x)
    code, out, _ = run(capsys, "detect", frames[0], "--defects", defects, "--json")
    assert code == 0 and json.loads(out)["count"] > 20


def test_defects_build_needs_three_frames_of_one_size(tmp_path, capsys):
    a, b = tmp_path / "a.fits", tmp_path / "b.fits"
    run(capsys, "simulate", "-o", a)
    run(capsys, "simulate", "-o", b, "--width", 512, "--height", 512)
    code, _, err = run(capsys, "defects", "build", a, a, "-o", tmp_path / "m.fits")
    assert code == 2 and "at least 3 frames" in err
    code, _, err = run(capsys, "defects", "build", a, a, b, "-o", tmp_path / "m.fits")
    assert code == 2 and "differ in size" in err
    code, _, err = run(capsys, "detect", b, "--defects", a)
    assert code == 2 and "not a Boresight defect map" in err


def test_detect_rejects_bad_settings(tmp_path, capsys):
    image = tmp_path / "frame.fits"
    run(capsys, "simulate", "-o", image)
    code, _, err = run(capsys, "detect", image, "--threshold-sigma", -1)
    assert code == 2 and "threshold_sigma" in err
    code, _, err = run(capsys, "detect", image, "--psf-sigma-px", 50)
    assert code == 2 and "psf_sigma_px" in err
    # A negative count would slice stars off the list's end, a zero gain make no SNR.
    for flag, value, word in (("--max-stars", -1, "max_stars"), ("--max-stars", 0, "max_stars"),
                              ("--gain-e-per-adu", 0, "gain_e_per_adu")):
        for fast in ((), ("--fast",)):
            code, out, err = run(capsys, "detect", image, flag, value, *fast)
            assert code == 2 and word in err and not out, (flag, value, fast)


def test_a_picture_or_map_that_cannot_be_written_is_refused_before_the_work(tmp_path, capsys):
    image = tmp_path / "frame.fits"
    run(capsys, "simulate", "-o", image)
    missing = tmp_path / "no" / "stars.png"
    for plot, word in ((missing, "does not exist; create it first"),
                       (tmp_path, "is a folder"),
                       (tmp_path / "stars.txt", "cannot draw a picture as '.txt'")):
        code, out, err = run(capsys, "detect", image, "--plot", plot)
        assert code == 2 and word in err and str(plot) in err and not out, plot
    code, out, err = run(capsys, "defects", "build", image, image, image, "-o",
                         tmp_path / "no" / "map.fits")
    # Refused for the folder before the frames are read (they are also too few).
    assert code == 2 and "does not exist" in err
    assert not (tmp_path / "no").exists() and sorted(p.name for p in tmp_path.iterdir()) == [
        "frame.fits", "frame.truth.json"]
