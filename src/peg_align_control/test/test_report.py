from types import SimpleNamespace

import matplotlib.colors as mcolors
import matplotlib.image as mpimg
import numpy as np
import pytest

from peg_align_control import report

T = np.linspace(0, np.pi / 2, 40)


def rows():
    return [SimpleNamespace(position=1, x=0.49, y=0.08, size_px2=17880.0, area_px2=15000.0, swept_angle=0.75,
                            step_x=0.05, step_y=-0.07),
            SimpleNamespace(position=2, x=0.54, y=0.01, size_px2=0.78, area_px2=0.5, swept_angle=np.pi / 2,
                            step_x=1e-4, step_y=0.0)]


def test_table_is_the_papers_table_one_in_mm():
    text = report.positions_table(rows())
    lines = text.splitlines()
    assert 'X (mm)' in lines[0] and 'size (px^2)' in lines[0] and 'area (px^2)' in lines[0]
    assert 'swept (deg)' in lines[0] and 'step (mm)' in lines[0]
    assert lines[2].split() == ['1', '490.00', '80.00', '17880.000', '15000.000', '43.0', '86.023']
    assert lines[3].split()[3] == '0.780' and lines[3].split()[5] == '90.0'


ELLIPSE = SimpleNamespace(a=30.0, b=5.0, c=120.0, d=-4.0, e=25.0, f=110.0, size_px2=2500.0,
                          sample_u=30 * np.cos(T) + 5 * np.sin(T) + 120,
                          sample_v=-4 * np.cos(T) + 25 * np.sin(T) + 110)


@pytest.fixture
def drawn(monkeypatch):
    """Each figure the report saves, kept (it is still written) so that its artists can be read."""
    figures = []
    save = report.save_figure

    def keep(fig, path):
        figures.append(fig)
        return save(fig, path)

    monkeypatch.setattr(report, 'save_figure', keep)
    return figures


def pixels_of(path, colour, tol=0.08) -> int:
    """How many pixels of the PNG have this matplotlib colour."""
    image = mpimg.imread(path)[..., :3]
    return int((np.abs(image - mcolors.to_rgb(colour)).max(axis=-1) < tol).sum())


def plotted(ax, marker):
    """The axes' lines drawn with this marker ('None': plain lines)."""
    return [line for line in ax.lines if line.get_marker() == marker]


def test_image_ellipses_figure_shows_each_fit_its_samples_and_centre(tmp_path, drawn):
    path = report.plot_image_ellipses([ELLIPSE], tmp_path / 'e.png', image_size=(256, 242))
    (fig,) = drawn
    ax, zoom = fig.axes
    for axis in (ax, zoom):
        (curve,) = plotted(axis, 'None')
        t = np.linspace(0, 2 * np.pi, len(curve.get_xdata()))
        np.testing.assert_allclose(curve.get_xdata(), 30 * np.cos(t) + 5 * np.sin(t) + 120)  # the fit, closed
        np.testing.assert_allclose(curve.get_ydata(), -4 * np.cos(t) + 25 * np.sin(t) + 110)
        (samples,) = plotted(axis, '.')
        np.testing.assert_array_equal(samples.get_xydata(),
                                      np.column_stack([ELLIPSE.sample_u, ELLIPSE.sample_v]))
        (centre,) = plotted(axis, '+')
        assert tuple(centre.get_xydata()[0]) == (120.0, 110.0)
        assert (axis.get_xlabel(), axis.get_ylabel()) == ('u (px)', 'v (px)')
    assert ax.get_xlim() == (-0.5, 255.5) and ax.get_ylim() == (241.5, -0.5)  # the image, rows down
    assert zoom.get_xlim() == (116.0, 124.0) and zoom.get_ylim() == (114.0, 106.0)  # 8 px around (C, F)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ['position 1: S = 2.5e+03 px$^2$']
    image = mpimg.imread(path)
    assert image.shape[:2] == (5 * 110, 11 * 110)
    assert pixels_of(path, curve.get_color()) > 300  # the curves and samples are in the picture


def test_positions_figure_shows_the_positions_the_final_step_and_the_hole(tmp_path, drawn):
    path = report.plot_positions(rows(), tmp_path / 'p.png', hole_xy=(0.5401, 0.01))
    (fig,) = drawn
    (ax,) = fig.axes
    (positions,) = plotted(ax, 'o')
    np.testing.assert_allclose(positions.get_xydata(), [[490.0, 80.0], [540.0, 10.0]])
    (path_line,) = plotted(ax, 'None')  # through the positions to where the last step ended
    np.testing.assert_allclose(path_line.get_xydata(), [[490.0, 80.0], [540.0, 10.0], [540.1, 10.0]])
    (final,) = plotted(ax, 's')
    np.testing.assert_allclose(final.get_xydata(), [[540.1, 10.0]])
    (hole,) = plotted(ax, 'x')
    np.testing.assert_allclose(hole.get_xydata(), [[540.1, 10.0]])
    assert [t.get_text() for t in ax.texts] == ['1', '2']
    assert (ax.get_xlabel(), ax.get_ylabel()) == ('X (mm, base_link)', 'Y (mm, base_link)')
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ['final', 'hole (simulator truth)']
    assert mpimg.imread(path).shape[:2] == (660, 660)
    assert pixels_of(path, 'C0') > 50 and pixels_of(path, 'C3') > 20  # markers drawn: positions, hole


def test_first_frame_figure_shows_the_frame_the_candidates_and_the_path(tmp_path, drawn):
    frame = np.full((242, 256), 180, np.uint8)
    path = report.plot_first_frame(frame, [(50.0, 60.0), (200.0, 30.0)], [(50, 60), (52, 61)],
                                   tmp_path / 'f.png', selected=(50.0, 60.0))
    (fig,) = drawn
    (ax,) = fig.axes
    (shown,) = ax.images
    np.testing.assert_array_equal(shown.get_array(), frame)
    assert shown.get_clim() == (0, 255)  # grey levels as they are, not stretched
    (candidates, other) = plotted(ax, 'o')
    assert tuple(candidates.get_xydata()[0]) == (50.0, 60.0) and tuple(other.get_xydata()[0]) == (200.0, 30.0)
    assert [t.get_text() for t in ax.texts] == ['hole 0', 'hole 1']
    (track,) = plotted(ax, 'None')
    np.testing.assert_array_equal(track.get_xydata(), [[50, 60], [52, 61]])
    (selected,) = plotted(ax, '+')
    assert tuple(selected.get_xydata()[0]) == (50.0, 60.0)
    # the frame fills its axes in the PNG: a third of the picture is its grey
    image = mpimg.imread(path)
    assert image.shape[:2] == (726, 770)
    assert pixels_of(path, str(180 / 255), tol=0.01) > 0.3 * image.shape[0] * image.shape[1]
