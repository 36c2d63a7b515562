"""`detector eval --depth-noise`: the localisation run again on noisy depth from the same
masks. With the exact model it must reproduce the exact depth's errors (a round trip); with
the D435 model each image gets noise, and the errors stay within what the noise explains."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.perception.evaluate import _NoisyLocalisation, generate_test_images
from takeapart.perception.fusion import fuse_mask
from takeapart.sim.depth_noise import DepthNoise


@pytest.fixture(scope="module")
def images():
    return generate_test_images(2, seed=777)


def _clean_errors(images) -> list[float]:
    out = []
    for g in images:
        for m, inst in zip(g.instance_masks(), g.meta["instances"], strict=True):
            f = fuse_mask(m, g.depth, g.intrinsics, g.T_world_camera)
            if f is not None:
                Tg = np.asarray(inst["T_world_obj"], float)
                out.append(1e3 * float(np.linalg.norm(f.centroid - Tg[:3, 3])))
    return out


def _noisy(images, model: DepthNoise) -> _NoisyLocalisation:
    n = _NoisyLocalisation(model, seed=3)
    for g in images:
        n.frame(g)
        for m, inst in zip(g.instance_masks(), g.meta["instances"], strict=True):
            n.add(m, inst, np.asarray(inst["T_world_obj"], float), truth_mask=True)
    return n


def test_the_exact_model_gives_the_exact_depths_errors(images):
    clean = _clean_errors(images)
    n = _noisy(images, DepthNoise.exact())
    assert clean and n.cen[True] == pytest.approx(clean, abs=1e-3)  # float32 depth: < 1 um
    fig = n.figures()
    assert fig["noisy_true_mask_centroid_error_mm_median"] == pytest.approx(np.median(clean),
                                                                           abs=1e-3)  # fmt: skip


def test_d435_noise_changes_the_errors_and_reports_its_model(images):
    clean = _clean_errors(images)
    n = _noisy(images, DepthNoise.d435())
    fig = n.figures()
    assert fig["depth_noise"]["model"] == "d435"
    assert fig["depth_noise"]["subpixel_rms"] == 0.08
    noisy = n.cen[True]
    assert len(noisy) + n.lost[True] == sum(len(g.meta["instances"]) for g in images)
    assert noisy != pytest.approx(clean[: len(noisy)], abs=1e-3)
    # the wrist camera looks from about 1 m: 4 mm RMS per pixel, averaged over a face
    assert np.median(noisy) < np.median(clean) + 10.0


def test_touches_border_hand_cases():
    from takeapart.perception.evaluate import touches_border

    m = np.zeros((6, 8), bool)
    assert not touches_border(m)
    m[2:4, 3:5] = True
    assert not touches_border(m)
    for edge in (np.s_[0, 4], np.s_[5, 4], np.s_[3, 0], np.s_[3, 7]):
        e = m.copy()
        e[edge] = True
        assert touches_border(e), edge


def test_the_whole_views_errors_are_those_of_the_masks_clear_of_the_edge(images):
    """The `_whole` figures: the same errors as all, restricted to the views whose mask stays
    clear of the image's edge (the exact model, so the errors are the exact depth's)."""
    from takeapart.perception.evaluate import touches_border

    n = _NoisyLocalisation(DepthNoise.exact(), seed=3)
    want = []
    for g in images:
        n.frame(g)
        for m, inst in zip(g.instance_masks(), g.meta["instances"], strict=True):
            Tg = np.asarray(inst["T_world_obj"], float)
            n.add(m, inst, Tg, truth_mask=False)
            f = fuse_mask(m, g.depth, g.intrinsics, g.T_world_camera)
            if f is not None and not touches_border(m):
                want.append(1e3 * float(np.linalg.norm(f.centroid - Tg[:3, 3])))
    assert 0 < len(want) < len(n.cen[False])  # some views are cut off, not all
    assert n.cen_whole == pytest.approx(want, abs=1e-3)
    assert n.figures()["noisy_centroid_error_mm_p90_whole"] == pytest.approx(
        np.percentile(want, 90), abs=1e-3)
