"""Keypoint undistortion against OpenCV on distorted synthetic cameras."""

import numpy as np
import pytest

from physguide_perception.undistort import DistortionError, distort_normalized, has_distortion, undistort_pixels

cv2 = pytest.importorskip('cv2')
K = np.array([[900.0, 0, 640], [0, 905.0, 360], [0, 0, 1]])
CASES = {'plumb_bob': np.array([-0.28, 0.09, 0.001, -0.0015, -0.012]),          # a wide-angle phone lens
         'rational_polynomial': np.array([-0.2, 0.05, 0.001, 0.001, 0.0, 0.1, 0.02, 0.001]),
         'equidistant': np.array([-0.05, 0.01, -0.003, 0.0005])}


def _rays(n=300, seed=0):
    rng = np.random.default_rng(seed)
    ideal = np.column_stack([rng.uniform(0, 1280, n), rng.uniform(0, 720, n)])
    return ideal, np.column_stack([(ideal[:, 0] - 640) / 900, (ideal[:, 1] - 360) / 905])


@pytest.mark.parametrize('model', sorted(CASES))
def test_undistortion_matches_opencv(model):
    d = CASES[model]
    ideal, norm = _rays()
    pts3 = np.column_stack([norm, np.ones(len(norm))])
    # OpenCV distorts the ideal rays: that is what the camera's detector sees
    if model == 'equidistant':
        seen = cv2.fisheye.projectPoints(pts3.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, d)[0].reshape(-1, 2)
        ref = cv2.fisheye.undistortPoints(seen.reshape(-1, 1, 2), K, d, P=K).reshape(-1, 2)
    else:
        seen = cv2.projectPoints(pts3, np.zeros(3), np.zeros(3), K, d)[0].reshape(-1, 2)
        ref = cv2.undistortPoints(seen.reshape(-1, 1, 2), K, d, P=K).reshape(-1, 2)
    dn = distort_normalized(norm, d, model)
    np.testing.assert_allclose(np.column_stack([dn[:, 0] * 900 + 640, dn[:, 1] * 905 + 360]), seen, atol=1e-6)
    assert np.abs(seen - ideal).max() > 20                      # the lens moves the corners by pixels
    mine = undistort_pixels(seen, K.ravel(), d, model)
    # OpenCV's answer (its fixed 5 iterations leave up to 0.6 px in the corners; ours converges)
    np.testing.assert_allclose(mine, ref, atol=1.0 if model != 'equidistant' else 1e-3)
    np.testing.assert_allclose(mine, ideal, atol=1e-3)          # and the true rays


def test_no_distortion_nan_and_bad_models():
    ideal, _ = _rays(5)
    assert not has_distortion([]) and not has_distortion([0, 0, 0, 0, 0]) and has_distortion([0.1])
    np.testing.assert_array_equal(undistort_pixels(ideal, K, [0.0] * 5), ideal)
    pts = ideal.copy()
    pts[2] = np.nan                                           # a keypoint the detector did not find
    out = undistort_pixels(pts, K, CASES['plumb_bob'])
    assert np.isnan(out[2]).all() and np.isfinite(np.delete(out, 2, axis=0)).all()
    with pytest.raises(DistortionError, match='not supported'):
        undistort_pixels(ideal, K, [0.1], 'kannala_brandt_9')
    with pytest.raises(DistortionError, match='positive'):
        undistort_pixels(ideal, np.zeros(9), [0.1])
