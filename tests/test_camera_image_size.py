"""A frame whose size is not the camera's is bad input, named at once (opnav.camera.PinholeCamera.check_image_size):
star ID would otherwise return an attitude and a field of view for a camera the frame did not come from (a
1280×960 camera file given for a 1392×1040 frame solved it 0.5° off with a 12.2° field instead of 13.2°)."""

from __future__ import annotations

import cv2
import numpy as np
import pandas as pd
import pytest

from opnav.camera import CameraModelError, PinholeCamera
from opnav.cli import main
from opnav.imageset import load_imageset
from opnav.navigation import ChainContext, run_frame
from opnav.tables import write_table


def test_the_sizes_are_named():
    camera = PinholeCamera.from_fov(80, 60, 10.0)
    camera.check_image_size(80, 60, "frame.png")
    with pytest.raises(CameraModelError, match=r"frame.png: the image is 64×48 px but the camera is 80×60 px"):
        camera.check_image_size(64, 48, "frame.png")


@pytest.fixture
def camera_file(tmp_path):
    path = tmp_path / "camera.yaml"
    path.write_text("width_px: 80\nheight_px: 60\nfov_x_deg: 10.0\n")
    return path


def test_cli_frame_of_another_size_exits_2_before_detection(tmp_path, camera_file, capsys):
    frame = tmp_path / "frame.png"
    cv2.imwrite(str(frame), np.random.default_rng(0).integers(0, 40, (48, 64), dtype=np.uint8))
    status = main(["starid", str(frame), "--camera", str(camera_file), "--epoch", "2025-01-01T00:00:00",
                   "-o", str(tmp_path / "s.parquet"), "--attitude", str(tmp_path / "a.parquet")])
    err = capsys.readouterr().err
    assert status == 2 and f"{frame}: the image is 64×48 px but the camera is 80×60 px" in err
    assert not (tmp_path / "s.parquet").exists()


def test_cli_table_detected_on_another_size_exits_2(tmp_path, camera_file, capsys):
    table = tmp_path / "detections.parquet"
    rows = {"det_id": [0], "x_px": [10.0], "y_px": [10.0], "sigma_x_px": [0.1], "sigma_y_px": [0.1], "flux": [1.0],
            "peak": [1.0], "npix": [9], "saturated": [False], "extended": [False], "snr": [50.0]}
    write_table(pd.DataFrame(rows), table, "detections",
                extra_metadata={"opnav.image_width_px": "1392", "opnav.image_height_px": "1040"})
    status = main(["starid", str(table), "--camera", str(camera_file), "--epoch", "2025-01-01T00:00:00",
                   "-o", str(tmp_path / "s.parquet"), "--attitude", str(tmp_path / "a.parquet")])
    assert status == 2 and "the image is 1392×1040 px but the camera is 80×60 px" in capsys.readouterr().err


def test_chain_records_a_frame_of_another_size_as_bad_input(request):
    imageset = load_imageset(request.config.rootpath / "config/imagesets/paper_lorri_synth.yaml")
    result = run_frame(ChainContext.for_imageset(imageset), np.zeros((128, 256)), "test1")
    assert (result.status, result.stage) == ("bad_input", "read")
    assert "the image is 256×128 px but the camera is 256×256 px" in result.reason
