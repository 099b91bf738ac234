"""Bad input through the module: the command line's one-line messages, as osteomap's exception classes."""
import gzip

import numpy as np
import pytest

import osteomap
from test_surfaces import CUBE_F, CUBE_V


def test_exception_classes():
    assert issubclass(osteomap.InvalidInput, osteomap.Error) and issubclass(osteomap.InvalidInput, ValueError)
    assert issubclass(osteomap.InvalidOption, osteomap.InvalidInput)
    assert issubclass(osteomap.IoError, OSError) and issubclass(osteomap.NotConverged, RuntimeError)


def test_missing_and_truncated_files_name_the_path(tmp_path, spine_files):
    missing = str(tmp_path / "none.nii.gz")
    with pytest.raises(osteomap.IoError) as e:
        osteomap.read_image(missing)
    assert e.value.input == missing or str(e.value).startswith(missing)
    assert "\n" not in str(e.value)
    truncated = tmp_path / "cut.nii.gz"
    data = gzip.decompress(open(spine_files["image"], "rb").read())
    truncated.write_bytes(gzip.compress(data[: len(data) // 2]))
    with pytest.raises(osteomap.IoError, match="cut.nii.gz"):
        osteomap.read_image(str(truncated))


def test_a_ct_given_as_a_mask_is_refused(spine_files):
    with pytest.raises(osteomap.InvalidInput, match="image rather than a label mask"):
        osteomap.read_labels(spine_files["image"])
    image, affine, _ = osteomap.read_image(spine_files["image"])
    with pytest.raises(osteomap.InvalidInput, match="label mask") as e:
        osteomap.extract_surfaces(image.astype(np.int32), affine)
    assert e.value.input == "labels"  # the argument is named, as the follow-up's and the spine's masks are
    with pytest.raises(osteomap.InvalidInput, match="label mask") as e:
        osteomap.check_label_map(image.astype(np.int32), affine)
    assert e.value.input == "labels"


def test_arrays_are_validated():
    affine = np.eye(4)
    with pytest.raises(osteomap.InvalidInput, match=r"^image: expected a 3-D array"):
        osteomap.map_texture(CUBE_V, CUBE_F, np.zeros((4, 4)), affine)
    with pytest.raises(osteomap.InvalidInput, match=r"^image: expected real grey levels, got dtype complex"):
        osteomap.map_texture(CUBE_V, CUBE_F, np.zeros((4, 4, 4), dtype=complex), affine)
    with pytest.raises(osteomap.InvalidInput, match=r"^vertices: expected an array of shape \(n, 3\)"):
        osteomap.classify_points(CUBE_V[:, :2], CUBE_F, np.zeros((1, 3)))
    bad = CUBE_V.copy()
    bad[3, 1] = np.nan
    with pytest.raises(osteomap.InvalidInput, match=r"^vertices: row 3 is not finite"):
        osteomap.classify_points(bad, CUBE_F, np.zeros((1, 3)))
    with pytest.raises(osteomap.InvalidInput, match=r"^faces: row 2 refers to vertex 8, outside 0..7"):
        f = CUBE_F.copy()
        f[2, 0] = 8
        osteomap.classify_points(CUBE_V, f, np.zeros((1, 3)))
    with pytest.raises(osteomap.InvalidInput, match=r"^faces: expected integer values, got dtype float64"):
        osteomap.classify_points(CUBE_V, CUBE_F.astype(float), np.zeros((1, 3)))
    flipped = CUBE_F.copy()
    flipped[0] = flipped[0][::-1]
    with pytest.raises(osteomap.InvalidInput, match=r"^faces: row \d+ cannot join the others"):
        osteomap.classify_points(CUBE_V, flipped, np.zeros((1, 3)))
    with pytest.raises(osteomap.InvalidInput, match=r"^affine: the affine's last row"):
        osteomap.extract_surfaces(np.ones((3, 3, 3), dtype=np.int32), np.ones((4, 4)))
    with pytest.raises(osteomap.InvalidInput, match=r"^affine: "):
        osteomap.extract_surfaces(np.ones((3, 3, 3), dtype=np.int32), np.diag([1.0, 0.0, 1.0, 1.0]))
    with pytest.raises(osteomap.InvalidInput, match=r"^labels: voxel \(1, 0, 0\) holds 0.5"):
        lab = np.zeros((3, 3, 3))
        lab[1, 0, 0] = 0.5
        osteomap.extract_surfaces(lab, affine)


def test_options_are_checked_and_named():
    labels = np.zeros((6, 6, 6), dtype=np.int32)
    labels[2:4, 2:4, 2:4] = 1
    affine = np.eye(4)
    with pytest.raises(osteomap.InvalidOption) as e:
        osteomap.extract_surfaces(labels, affine, smoothing_sigma=1.0)
    assert e.value.input == "smoothing_sigma" and "accepted: smoothing_sigma_vox" in str(e.value)
    with pytest.raises(osteomap.InvalidOption) as e:
        osteomap.map_texture(CUBE_V, CUBE_F, np.zeros((4, 4, 4)), affine, criteria="euclidean,inner")
    assert e.value.input == "criteria" and "inner" in str(e.value)
    with pytest.raises(osteomap.InvalidOption, match="^threads: must be ≥ 1"):
        osteomap.extract_surfaces(labels, affine, threads=0)
    with pytest.raises(osteomap.InvalidOption, match="^search_radius_mm: expected a number"):
        osteomap.map_texture(CUBE_V, CUBE_F, np.zeros((4, 4, 4)), affine, search_radius_mm="5")
    with pytest.raises(osteomap.InvalidInput, match="label 9"):
        osteomap.extract_surfaces(labels, affine, only=[9])
    with pytest.raises(osteomap.InvalidOption, match="^convention: unknown label convention 'vers'"):
        osteomap.map_surfaces(np.zeros((6, 6, 6)), labels, affine, convention="vers")


def test_doubtful_results_warn():
    labels = np.zeros((8, 8, 8), dtype=np.int32)
    labels[1:3, 1:3, 1:3] = 1
    labels[5:7, 5:7, 5:7] = 1  # an island
    with pytest.warns(osteomap.OsteomapWarning, match="components"):
        s = osteomap.extract_surfaces(labels, np.eye(4))
    assert s[1]["stats"]["components"] == 2 and s[1]["warnings"]
