"""The metric registry: identities, closed forms, and inputs that must be refused."""

import math
import subprocess
import sys

import numpy as np
import pytest

from reports import metrics as M

RNG = np.random.default_rng(7)
IMG = RNG.random((24, 32, 3)) * 1.5  # linear, some values above 1


@pytest.mark.parametrize("name", list(M.METRICS))
def test_image_against_itself(name):
    r = M.METRICS[name](IMG, IMG)
    expected = {"psnr": math.inf, "ssim": 1.0}.get(name, 0.0)
    assert r.value == pytest.approx(expected, abs=1e-9) if math.isfinite(expected) else r.value == expected
    assert r.map.shape == IMG.shape[:2] and np.isfinite(r.map).all()


@pytest.mark.parametrize("name", list(M.METRICS))
def test_rgba_accepted_alpha_ignored(name):
    rgba = np.dstack([IMG, np.zeros(IMG.shape[:2])])
    other = np.dstack([IMG * 0.5, np.ones(IMG.shape[:2])])
    assert M.METRICS[name](rgba, other).value == pytest.approx(M.METRICS[name](IMG, IMG * 0.5).value)


def test_rmse_of_a_constant_offset():
    assert M.rmse(IMG + 0.25, IMG).value == pytest.approx(0.25)
    # the map's RMS is the pooled value
    r = M.rmse(IMG, IMG * 0.3)
    assert np.sqrt(np.mean(r.map.astype(np.float64) ** 2)) == pytest.approx(r.value, rel=1e-6)


def test_relmse_closed_form():
    ref = np.full((8, 8, 3), 0.5)
    assert M.relmse(ref * 1.2, ref).value == pytest.approx(0.1 ** 2 / (0.25 + 0.01))


def test_psnr_closed_form():
    # a constant offset of 0.1 in display values: MSE = 0.01, PSNR = 20 dB
    ref = np.full((8, 8, 3), 0.2)
    v = M.display(ref) + 0.1
    test = np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)  # back to linear
    assert M.psnr(test, ref).value == pytest.approx(20.0, rel=1e-6)


def test_psnr_values_above_one_clip_in_display():
    assert M.psnr(np.full((4, 4, 3), 3.0), np.full((4, 4, 3), 1.0)).value == math.inf


def test_ssim_of_constant_images():
    # σ = 0 everywhere: SSIM = (2ab + C₁)/(a² + b² + C₁) of the display values.
    a_lin, b_lin = 0.5, 0.1
    a, b = M.display(np.array(a_lin)), M.display(np.array(b_lin))
    c1 = 0.01 ** 2
    expect = (2 * a * b + c1) / (a * a + b * b + c1)
    got = M.ssim(np.full((16, 16, 3), a_lin), np.full((16, 16, 3), b_lin)).value
    assert got == pytest.approx(float(expect), rel=1e-9)


def test_ssim_is_symmetric_and_drops_with_noise():
    noisy = np.clip(IMG + RNG.normal(0, 0.1, IMG.shape), 0, None)
    assert M.ssim(IMG, noisy).value == pytest.approx(M.ssim(noisy, IMG).value)
    assert M.ssim(IMG, noisy).value < 0.99


def test_ciede2000_black_against_white_is_100():
    # L* 100 vs 0, no chroma: ΔE₀₀ = ΔL′ / S_L with L̄′ = 50, S_L = 1.
    r = M.ciede2000(np.ones((4, 4, 3)), np.zeros((4, 4, 3)))
    assert r.value == pytest.approx(100.0, abs=1e-3)


def test_ciede2000_matches_colour_on_lab():
    import colour

    t, r = np.full((1, 1, 3), [0.4, 0.2, 0.1]), np.full((1, 1, 3), [0.35, 0.25, 0.1])
    lab = [colour.XYZ_to_Lab(colour.sRGB_to_XYZ(M.display(x))) for x in (t, r)]
    assert M.ciede2000(t, r).value == pytest.approx(float(colour.delta_E(lab[0], lab[1], method="CIE 2000")[0, 0]))


def test_flip_grows_with_the_difference():
    small = M.flip(IMG * 1.05, IMG).value
    large = M.flip(IMG * 2.0, IMG).value
    assert 0 < small < large <= 1


def test_flip_on_black_reference_does_not_exit():
    # The package exits the interpreter when it computes an empty exposure range
    # (e.g. a reference mostly black); run in a child so a regression cannot kill pytest.
    code = ("import numpy as np; from reports import metrics as M\n"
            "z = np.zeros((16, 16, 3)); half = z.copy(); half[:, :4] = 1.0\n"
            "print(M.flip(z, z).value, M.flip(z + 1, z).value, M.flip(half, half * 0.5).value)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    a, b, c = map(float, out.stdout.split())
    assert a == 0.0 and 0 < b <= 1 and 0 < c <= 1


def test_flip_sys_exit_never_escapes(monkeypatch):
    import flip_evaluator

    def exits(*a, **k):
        print("Invalid tonemapper.\nExiting.")
        sys.exit(1)

    monkeypatch.setattr(flip_evaluator, "evaluate", exits)
    with pytest.raises(M.MetricError, match="FLIP refused"):
        M.flip(IMG, IMG)


def test_flip_bad_ppd_is_refused_before_the_package_sees_it():
    with pytest.raises(M.MetricError, match="pixels per degree"):
        M.flip(IMG, IMG, ppd=-1)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("name", list(M.METRICS))
def test_non_finite_input_is_rejected(name, bad):
    img = IMG.copy()
    img[3, 5, 1] = bad
    with pytest.raises(M.MetricError, match="row 3, column 5"):
        M.METRICS[name](img, IMG)
    with pytest.raises(M.MetricError, match="reference image"):
        M.METRICS[name](IMG, img)


@pytest.mark.parametrize("shape", [(4, 4), (4, 4, 2), (4, 4, 5), (0, 4, 3)])
def test_bad_shapes_are_rejected(shape):
    with pytest.raises(M.MetricError, match="expected|empty"):
        M.rmse(np.zeros(shape), np.zeros(shape))


def test_size_mismatch_is_rejected():
    with pytest.raises(M.MetricError, match="differ in size"):
        M.flip(np.zeros((4, 4, 3)), np.zeros((4, 5, 3)))


def test_noise_floor_and_within_noise():
    truth = RNG.random((32, 32, 3))
    half_a = truth + RNG.normal(0, 0.02, truth.shape)
    half_b = truth + RNG.normal(0, 0.02, truth.shape)
    floor = M.noise_floor(half_a, half_b, names=["rmse", "psnr"])
    # the difference of two halves has twice each half's variance
    assert floor["rmse"] == pytest.approx(0.02 * math.sqrt(2), rel=0.1)
    assert M.within_noise("rmse", 0.01, floor["rmse"]) and not M.within_noise("rmse", 0.5, floor["rmse"])
    assert M.within_noise("psnr", 60.0, floor["psnr"]) and not M.within_noise("psnr", 10.0, floor["psnr"])


def test_evaluate_every_metric_named():
    out = M.evaluate(IMG * 0.9, IMG)
    assert set(out) == set(M.METRICS)
    with pytest.raises(M.MetricError, match="unknown metric"):
        M.evaluate(IMG, IMG, names=["nope"])


# -- the best-fit ambient (reports.bestfit.best_fit_ambient) ------------------------------


def test_best_fit_ambient_closed_form():
    from reports.bestfit import best_fit_ambient

    rng = np.random.default_rng(3)
    D, A = rng.random((8, 8, 3)) * 0.5, rng.random((8, 8, 3)) * 0.2
    b = best_fit_ambient(D, A, D + 0.7 * A)
    assert b["k"] == pytest.approx(0.7) and b["error_best"] == pytest.approx(0.0, abs=1e-12)
    assert not b["clamped"] and b["k_rgb"] == pytest.approx([0.7] * 3)


def test_best_fit_ambient_is_never_negative():
    """Where the local direct light alone is already brighter than the reference, the
    unconstrained optimum is negative: no ambient any scene may have. k* = 0 then, and
    the error left is the one without ambient."""
    from reports.bestfit import best_fit_ambient

    rng = np.random.default_rng(4)
    D, A = rng.random((8, 8, 3)) * 0.5 + 0.2, rng.random((8, 8, 3)) * 0.2
    A[..., 0] *= 0.1
    R = D - 2.0 * A  # the reference darker than the local direct light
    R[..., 0] = D[..., 0] + 0.5 * A[..., 0]  # but red wants some ambient
    b = best_fit_ambient(D, A, R)
    assert b["k"] == 0.0 and b["clamped"] and b["k_unconstrained"] < 0
    assert b["error_best"] == pytest.approx(b["error_none"])
    assert b["k_rgb"][0] == pytest.approx(0.5) and b["k_rgb"][1:] == [0.0, 0.0]
    assert b["clamped_rgb"] == [False, True, True]
    # the clamped k is the best k ≥ 0: no k on a grid of k ≥ 0 does better
    for k in np.linspace(0, 2, 41):
        assert b["error_best"] <= float(np.sqrt(np.mean((D + k * A - R) ** 2))) + 1e-12


def test_terminal_says_no_ambient_helps():
    from types import SimpleNamespace

    from reports.compare import format_tables

    best = {"k": 0.0, "k_unconstrained": -4.2, "clamped": True, "error_best": 0.12, "error_as_is": 0.2,
            "error_none": 0.12}
    chain = [SimpleNamespace(label="local, Gouraud", error=0.2)]
    a = SimpleNamespace(scene=SimpleNamespace(name="red", render=SimpleNamespace(shading="smooth")),
                        local=SimpleNamespace(metadata={}), reference=SimpleNamespace(metadata={"spp": 8}),
                        plan=SimpleNamespace(ref_spp=8), metrics={}, floor={}, chain=chain, steps=[],
                        best_fit=best, factors=[], speed_summary="", notes=[], status="ok", rounds=[],
                        problems=[], warnings=[], program=None, mapping=[])
    text = format_tables(a)
    assert "k* = 0: no ambient term helps here" in text and "-4.200" in text and "0.1200" in text


def test_a_light_source_seen_directly_is_left_out_of_the_errors():
    """A lamp brighter than 1 (an emissive quad of radiance 30) can only be clamped by
    the local model; its pixels, and the ring of edge pixels around them, are left out
    of every error of the analysis, and nothing else is."""
    import scenes
    import phong
    from reports import masks

    scene = scenes.parse("""
[camera]
eye = [0.0, 0.0, 5.0]
target = [0.0, 0.0, 0.0]
resolution = [48, 32]
[materials.lamp]
emission = [30.0, 30.0, 30.0]
[[objects]]
shape = "plane"
rotate = [[90.0, 1.0, 0.0, 0.0]]
scale = 5.0
[[objects]]
shape = "plane"
material = "lamp"
rotate = [[90.0, 1.0, 0.0, 0.0]]
translate = [0.0, 0.0, 0.1]
scale = 0.3
""")
    local = phong.render(scene)
    mask = masks.seen_bright_emitters(scene, local)
    lamp = np.rint(local.layers["object"]) == 1
    assert mask is not None and mask[lamp].all() and mask.sum() > lamp.sum() and mask.mean() < 0.2
    ref = local.rgb.astype(np.float64).copy()
    ref[lamp] = 30.0  # what the reference sees there
    assert masks.measure(local.rgb, ref, None, mask=mask)["rmse"] == 0.0
    assert masks.measure(local.rgb, ref, None)["rmse"] > 1.0  # without the mask the lamp dominates
    ref[~mask] += 0.1
    assert masks.measure(local.rgb, ref, None, mask=mask)["rmse"] > 0.05
    dim = scenes.parse(scene.source.replace("30.0, 30.0, 30.0", "0.5, 0.5, 0.5"))
    assert masks.seen_bright_emitters(dim, phong.render(dim)) is None


def test_ssim_border_convention_is_scikit_images_cropped_mean():
    """The value is the mean of the SSIM map without half a window (5 px) at each
    border; the map itself covers the whole image (reflective border)."""
    rng = np.random.default_rng(3)
    a = rng.random((40, 50, 3)).astype(np.float32)
    b = np.clip(a + rng.normal(0, 0.05, a.shape), 0, 1).astype(np.float32)
    r = M.ssim(b, a)
    assert r.map.shape == (40, 50)
    assert r.value == pytest.approx(float(r.map[5:-5, 5:-5].mean()), rel=1e-5)
    assert r.value != pytest.approx(float(r.map.mean()), rel=1e-6)


def test_psnr_matches_its_definition_on_display_values():
    rng = np.random.default_rng(4)
    a = rng.random((16, 16, 3)).astype(np.float32) * 0.5
    b = a + 0.01
    mse = np.mean((M.display(b) - M.display(a)) ** 2)
    assert M.psnr(b, a).value == pytest.approx(10 * np.log10(1 / mse), rel=1e-6)
