from types import SimpleNamespace

import matplotlib.image as mpimg
import numpy as np

from peg_align_control import report


def rows():
    return [SimpleNamespace(position=1, x=0.49, y=0.08, size_px2=17880.0, area_px2=15000.0, step_x=0.05,
                            step_y=-0.07),
            SimpleNamespace(position=2, x=0.54, y=0.01, size_px2=0.78, area_px2=0.5, step_x=1e-4, step_y=0.0)]


def test_table_is_the_papers_table_one_in_mm():
    text = report.positions_table(rows())
    lines = text.splitlines()
    assert 'X (mm)' in lines[0] and 'size (px^2)' in lines[0] and 'area (px^2)' in lines[0]
    assert lines[2].split()[:5] == ['1', '490.00', '80.00', '17880.000', '15000.000']
    assert lines[3].split()[3] == '0.780'


def test_figures_are_written_and_read_back(tmp_path):
    t = np.linspace(0, np.pi / 2, 40)
    ellipse = SimpleNamespace(a=30.0, b=5.0, c=120.0, d=-4.0, e=25.0, f=110.0, size_px2=2500.0,
                              sample_u=30 * np.cos(t) + 5 * np.sin(t) + 120,
                              sample_v=-4 * np.cos(t) + 25 * np.sin(t) + 110)
    paths = [report.plot_image_ellipses([ellipse], tmp_path / 'e.png', image_size=(256, 242)),
             report.plot_positions(rows(), tmp_path / 'p.png', hole_xy=(0.5401, 0.01)),
             report.plot_first_frame(np.full((242, 256), 180, np.uint8), [(50.0, 60.0)], [(50, 60), (52, 61)],
                                     tmp_path / 'f.png', selected=(50.0, 60.0))]
    for path in paths:
        image = mpimg.imread(path)
        assert image.shape[0] > 300 and image.std() > 0.01  # a real picture, not blank

