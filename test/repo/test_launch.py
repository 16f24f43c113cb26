"""
The launch file and the packaging that installs it (package.xml, setup.py).

``launch`` and ``launch_ros`` are not on PyPI, so where they cannot be imported
the launch file runs against small stand-ins that record what it builds; with a
ROS installation the real classes are used.
"""

import ast
import importlib.util
from pathlib import Path
import py_compile
import sys
import types
import xml.etree.ElementTree as ElementTree

from ament_flake8.main import main_with_errors
from ament_pep257.main import main as pep257_main

ROOT = Path(__file__).resolve().parents[2]
LAUNCH_FILE = ROOT / 'launch' / 'dr_stereo.launch.py'
ARGUMENTS = ('namespace', 'params_file', 'use_sim_time', 'left_namespace', 'right_namespace')


def console_scripts():
    """Return {name: target} of setup.py's console_scripts entry points."""
    tree = ast.parse((ROOT / 'setup.py').read_text())
    scripts = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and \
                ' = ' in node.value and ':' in node.value:
            name, target = node.value.split(' = ')
            scripts[name.strip()] = target.strip()
    return scripts


def string_constants(path):
    """Return every string literal in a Python file."""
    return {node.value for node in ast.walk(ast.parse(path.read_text()))
            if isinstance(node, ast.Constant) and isinstance(node.value, str)}


def test_launch_file_compiles_and_names_the_node_executable_and_config(tmp_path):
    """It compiles, starts the setup.py executable of the node and uses the shared config."""
    py_compile.compile(str(LAUNCH_FILE), cfile=str(tmp_path / 'launch.pyc'), doraise=True)
    strings = string_constants(LAUNCH_FILE)
    assert console_scripts()['dr_stereo_node'] == 'dr_stereo_ros.commands.node:main'
    assert {'dr_stereo_ros', 'dr_stereo_node', 'config', 'dr_stereo.yaml'} <= strings
    assert set(ARGUMENTS) <= strings
    assert (ROOT / 'config' / 'dr_stereo.yaml').is_file()
    assert 'get_package_share_directory' in LAUNCH_FILE.read_text()


def test_launch_file_follows_the_package_style():
    """ament_flake8 and ament_pep257, as for the package itself."""
    rc, errors = main_with_errors(argv=[str(LAUNCH_FILE)])
    assert rc == 0, '\n'.join(errors)
    assert pep257_main(argv=[str(LAUNCH_FILE.parent)]) == 0


def test_setup_installs_the_launch_and_config_files():
    """data_files put launch/*.launch.py into share/dr_stereo_ros/launch."""
    text = (ROOT / 'setup.py').read_text()
    assert "('share/' + package_name + '/launch', glob('launch/*.launch.py'))" in text
    assert "('share/' + package_name + '/config', glob('config/*.yaml'))" in text


def test_package_xml_declares_what_the_code_imports():
    """Every ROS package imported by the node and by the launch file is an exec_depend."""
    root = ElementTree.parse(ROOT / 'package.xml').getroot()
    depends = {e.text for e in root.iter('exec_depend')}
    assert {'rclpy', 'rcl_interfaces', 'builtin_interfaces', 'sensor_msgs', 'stereo_msgs',
            'std_msgs', 'diagnostic_msgs', 'launch', 'launch_ros',
            'ament_index_python'} <= depends
    imported = set()
    for path in (ROOT / 'dr_stereo_ros' / 'ros').glob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                imported.add(node.module.split('.')[0])
            elif isinstance(node, ast.Import):
                imported.update(a.name.split('.')[0] for a in node.names)
    ros_packages = {m for m in imported if m.endswith(('_msgs', '_interfaces')) or m == 'rclpy'}
    assert ros_packages <= depends, ros_packages - depends


class _Recorded:
    """A stand-in launch class: keeps its constructor arguments."""

    def __init__(self, *args, **kwargs):
        """Record ``args`` and ``kwargs``."""
        self.args = args
        self.kwargs = kwargs


def _stand_ins():
    """Return fake launch / launch_ros modules with recording classes."""
    classes = {name: type(name, (_Recorded,), {}) for name in (
        'LaunchDescription', 'DeclareLaunchArgument', 'LaunchConfiguration', 'Node',
        'ParameterValue', 'SetEnvironmentVariable')}
    modules = {
        'launch': {'LaunchDescription': classes['LaunchDescription']},
        'launch.actions': {'DeclareLaunchArgument': classes['DeclareLaunchArgument'],
                           'SetEnvironmentVariable': classes['SetEnvironmentVariable']},
        'launch.substitutions': {'LaunchConfiguration': classes['LaunchConfiguration']},
        'launch_ros': {},
        'launch_ros.actions': {'Node': classes['Node']},
        'launch_ros.parameter_descriptions': {'ParameterValue': classes['ParameterValue']},
    }
    fakes = {}
    for name, attributes in modules.items():
        module = types.ModuleType(name)
        module.__dict__.update(attributes)
        fakes[name] = module
    return fakes, classes


def _load_launch_module():
    spec = importlib.util.spec_from_file_location('dr_stereo_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _real_launch_available():
    try:
        return importlib.util.find_spec('launch_ros') is not None
    except ValueError:
        return False


def test_generate_launch_description(tmp_path, monkeypatch):
    """Five arguments (params_file defaults to the installed config) and the node action."""
    import ament_index_python.packages as packages
    share = tmp_path / 'share' / 'dr_stereo_ros'
    asked = []
    monkeypatch.setattr(packages, 'get_package_share_directory',
                        lambda name: asked.append(name) or str(share))
    if _real_launch_available():  # a ROS installation: the real classes
        from launch import LaunchDescription
        from launch.actions import DeclareLaunchArgument
        from launch_ros.actions import Node
        description = _load_launch_module().generate_launch_description()
        assert isinstance(description, LaunchDescription)
        declared = [e for e in description.entities if isinstance(e, DeclareLaunchArgument)]
        assert [a.name for a in declared] == list(ARGUMENTS)
        assert sum(isinstance(e, Node) for e in description.entities) == 1
        assert asked == ['dr_stereo_ros']
        return
    fakes, classes = _stand_ins()
    for name, module in fakes.items():
        monkeypatch.setitem(sys.modules, name, module)
    description = _load_launch_module().generate_launch_description()
    assert isinstance(description, classes['LaunchDescription'])
    entities = description.args[0]
    declared = {e.args[0]: e.kwargs for e in entities
                if isinstance(e, classes['DeclareLaunchArgument'])}
    assert list(declared) == list(ARGUMENTS)
    assert declared['params_file']['default_value'] == str(share / 'config' / 'dr_stereo.yaml')
    assert declared['namespace']['default_value'] == ''
    assert declared['use_sim_time']['default_value'] == 'false'
    assert asked == ['dr_stereo_ros']
    nodes = [e for e in entities if isinstance(e, classes['Node'])]
    assert len(nodes) == 1
    node = nodes[0].kwargs
    assert (node['package'], node['executable']) == ('dr_stereo_ros', 'dr_stereo_node')
    assert node['namespace'].args == ('namespace',)
    params_file, overrides = node['parameters']
    assert params_file.args == ('params_file',)
    sim_time = overrides['use_sim_time']
    assert sim_time.args[0].args == ('use_sim_time',) and sim_time.kwargs == {'value_type': bool}
    # Each input goes to <left|right>_namespace/<topic>; the defaults keep the names.
    assert declared['left_namespace']['default_value'] == 'left'
    assert declared['right_namespace']['default_value'] == 'right'
    remapped = {}
    for name, (camera_namespace, suffix) in node['remappings']:
        remapped[name] = (camera_namespace.args[0], suffix)
    assert remapped == {
        f'{side}/{topic}': (f'{side}_namespace', f'/{topic}')
        for side in ('left', 'right')
        for topic in ('image_rect', 'image_rect/compressed', 'camera_info')}


def _launch_entities(tmp_path, monkeypatch):
    """Return the entities and stand-in classes of the launch description (stand-ins)."""
    import ament_index_python.packages as packages
    monkeypatch.setattr(packages, 'get_package_share_directory', lambda name: str(tmp_path))
    fakes, classes = _stand_ins()
    for name, module in fakes.items():
        monkeypatch.setitem(sys.modules, name, module)
    return _load_launch_module().generate_launch_description().args[0], classes


def test_launch_sets_the_bundled_transport_unless_the_user_chose_one(tmp_path, monkeypatch):
    """Nothing set: both profile variables name the bundled profile; a user's stays."""
    from dr_stereo_ros.transport import bundled_profile
    monkeypatch.chdir(tmp_path)
    for name in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                 'FASTDDS_BUILTIN_TRANSPORTS', 'RMW_IMPLEMENTATION'):
        monkeypatch.delenv(name, raising=False)
    entities, classes = _launch_entities(tmp_path, monkeypatch)
    settings = {e.args for e in entities if isinstance(e, classes['SetEnvironmentVariable'])}
    profile = str(bundled_profile())
    assert settings == {('FASTRTPS_DEFAULT_PROFILES_FILE', profile),
                        ('FASTDDS_DEFAULT_PROFILES_FILE', profile)}
    # Set before the node action, so that it (and any node after) inherits them.
    kinds = [type(e).__name__ for e in entities]
    assert kinds.index('Node') > max(i for i, k in enumerate(kinds)
                                     if k == 'SetEnvironmentVariable')
    monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', str(tmp_path / 'mine.xml'))
    entities, classes = _launch_entities(tmp_path, monkeypatch)
    assert not [e for e in entities if isinstance(e, classes['SetEnvironmentVariable'])]
