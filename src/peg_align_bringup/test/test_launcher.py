"""The launcher's configuration: presets under -p overrides, clear errors (no processes started)."""

import pytest
import yaml

from peg_align_bringup.launcher import GRAPH, default_config, load_config
from puma_sim import presets


def sim(config):
    return config['puma_sim_node']['ros__parameters']


def test_the_realistic_preset_is_installed_and_lies_over_the_config():
    assert 'realistic' in presets.preset_paths()
    assert 'puma_sim' not in presets.preset_paths()  # the full defaults are not a preset
    shipped = presets.preset_parameters('realistic')
    assert shipped['scene_style'] != 'plain' and shipped['distortion_k1'] < 0 and shipped['exposure_s'] > 0
    plain = sim(load_config(default_config()))
    config = load_config(default_config(), ['puma_sim_node.noise_sigma=0.25'], ['realistic'])
    for name, value in shipped.items():
        if name != 'noise_sigma':
            assert sim(config)[name] == value
    assert sim(config)['noise_sigma'] == 0.25  # -p wins over the preset
    assert {k: v for k, v in sim(config).items() if k not in shipped} == \
        {k: v for k, v in plain.items() if k not in shipped}


def test_unknown_preset_and_bad_files_are_refused_with_a_reason(tmp_path):
    with pytest.raises(ValueError, match="no simulator preset 'glossy'.*realistic"):
        load_config(default_config(), [], ['glossy'])
    bad = tmp_path / 'bad.yaml'
    bad.write_text('puma_sim_node: [1, 2]\n')
    with pytest.raises(ValueError, match='not a ROS 2 parameters file'):
        load_config(bad)
    bad.write_text('puma_sim_node: {ros__parameters: {seed: 3}\n')  # unclosed
    with pytest.raises(ValueError, match='cannot read parameters file'):
        load_config(bad)
    good = tmp_path / 'good.yaml'
    good.write_text(yaml.safe_dump({'puma_sim_node': {'ros__parameters': {'seed': 3}}}))
    assert sim(load_config(good))['seed'] == 3


def test_launcher_config_derives_the_servers_cell_facts(tmp_path):
    config = tmp_path / 'c.yaml'
    config.write_text('puma_sim_node:\n  ros__parameters:\n    table_height_m: 0.08\n'
                      '    block_height_m: 0.04\n    probe_length_m: 0.11\n')
    loaded = load_config(config, ['puma_sim_node.seed=3', 'align_server.timeout_s=20.0'])
    assert loaded['puma_sim_node']['ros__parameters']['seed'] == 3
    server = loaded['align_server']['ros__parameters']
    assert server['hole_top_z_m'] == 0.12 and server['timeout_s'] == 20.0
    assert 'probe_length_m' not in server  # the tool is the driver's: it reports the tool pose
    assert [spec.name for spec in GRAPH] == ['puma_sim_node', 'tracker', 'ellipse_fitter', 'align_server']


def test_launcher_refuses_an_override_for_no_node(tmp_path):
    config = tmp_path / 'c.yaml'
    config.write_text('{}\n')
    with pytest.raises(ValueError, match="no node 'camera'"):
        load_config(config, ['camera.fov=1'])


def test_a_node_that_exits_is_restarted_a_bounded_number_of_times_a_minute(tmp_path, monkeypatch):
    import subprocess

    from peg_align_bringup.launcher import GRAPH, Graph, NodeRun, Respawn

    spawned, procs = [], []

    def spawn(spec, log, mode='w'):
        spawned.append((spec.name, mode))
        procs.append(subprocess.Popen(['sleep', '30']))
        return procs[-1]

    graph = Graph({}, tmp_path, quiet=True, respawn=Respawn(delay_s=0.0, max_per_minute=2))
    monkeypatch.setattr(graph, '_spawn', spawn)
    monkeypatch.setattr(Graph, '_wait_ready', staticmethod(lambda run, timeout_s, offset=0: None))
    log = tmp_path / 'tracker.log'
    log.write_text('tracker ready\n')
    run = NodeRun(GRAPH[1], subprocess.Popen(['true']), log)
    run.proc.wait()
    try:
        graph._restart(run, -9)
        graph._restart(run, -9)
        assert spawned == [('tracker', 'a'), ('tracker', 'a')]  # its log goes on, appended
        with pytest.raises(RuntimeError, match=r'tracker exited \(-9; see .*\) and was restarted 2 time\(s\) '
                                               r'within a minute already'):
            graph._restart(run, -9)
        run.restarts = [t - 61.0 for t in run.restarts]  # a minute later the budget is back
        graph._restart(run, -9)
        assert len(spawned) == 3
        off = Graph({}, tmp_path / 'off', quiet=True, respawn=Respawn(max_per_minute=0))
        with pytest.raises(RuntimeError, match='respawn is off'):
            off._restart(NodeRun(GRAPH[1], run.proc, log), 1)
    finally:
        for proc in procs:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize('argv, line', [
    (['--preset', 'glossy'], "[launcher] error: no simulator preset 'glossy' (presets: realistic)"),
    (['-p', 'seed=3'], "[launcher] error: override 'seed=3' is not node.parameter=value"),
    (['--respawn-delay', '-1'], '[launcher] error: --respawn-delay and --max-respawns must be >= 0'),
], ids=['unknown preset', 'override without a node', 'negative respawn delay'])
def test_a_bad_command_line_is_one_error_line_and_exit_1_with_no_node_started(argv, line, tmp_path,
                                                                             monkeypatch, capsys):
    from peg_align_bringup import launcher

    monkeypatch.setattr(launcher, 'interrupt_on_signals', lambda: None)  # pytest keeps its own handlers
    monkeypatch.setattr(launcher.subprocess, 'Popen',
                        lambda *a, **k: pytest.fail(f'a process was started: {a}'))
    with pytest.raises(SystemExit) as done:
        launcher.main([*argv, '--log-dir', str(tmp_path / 'logs')])
    assert done.value.code == 1
    assert capsys.readouterr().out.splitlines() == [line, '[launcher] all nodes stopped']
