"""The workspace is made of real ament packages, declares what it uses, and installs where ROS looks.

These checks make a missing dependency or a mis-declared package fail here,
at test time on every machine, instead of on a lab's full ROS install.
"""

import configparser
import functools
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

REPO = Path(__file__).resolve().parents[1]
INSTALL = REPO / 'install'
PYTHON_PACKAGES = ['softfd_sim', 'softfd_identify', 'softfd_monitor', 'softfd_arduino_bridge']
ALL_PACKAGES = ['softfd_msgs', *PYTHON_PACKAGES]

# Python import name -> the rosdep key a package.xml must declare for it.
ROSDEP_KEYS = {
    'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib', 'serial': 'python3-serial', 'numba': 'python3-numba',
    'threadpoolctl': 'python3-threadpoolctl', 'tqdm': 'python3-tqdm',
}
# Imports with no rosdep key: they must be pinned in requirements.in instead
# (see docs/development.md, "Dependencies").
PIP_ONLY = {'rosbags': 'rosbags', 'pysindy': 'pysindy', 'cobs': 'cobs'}


def manifest(package):
    return parse_package(REPO / package / 'package.xml')


def declared_dependencies(package):
    pkg = manifest(package)
    return {d.name for d in pkg.build_depends + pkg.exec_depends + pkg.buildtool_depends}


@pytest.mark.parametrize('package', ALL_PACKAGES)
def test_manifest_is_format_3_and_named_after_its_folder(package):
    pkg = manifest(package)
    assert pkg.package_format == 3
    assert pkg.name == package
    expected = 'ament_cmake' if package == 'softfd_msgs' else 'ament_python'
    assert pkg.get_build_type() == expected
    assert pkg.licenses and pkg.maintainers


@pytest.mark.parametrize('package', PYTHON_PACKAGES)
def test_python_package_installs_executables_into_lib(package):
    config = configparser.ConfigParser()
    config.read(REPO / package / 'setup.cfg')
    assert config['install']['install_scripts'] == f'$base/lib/{package}'
    assert config['develop']['script_dir'] == f'$base/lib/{package}'
    assert (REPO / package / 'resource' / package).is_file()
    assert (REPO / package / package / '__init__.py').is_file()
    assert f"package_name = '{package}'" in (REPO / package / 'setup.py').read_text()


@pytest.mark.parametrize('package', ALL_PACKAGES)
def test_package_is_on_the_ament_index_of_the_install_space(package):
    prefix = INSTALL / package
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / package).is_file()
    assert (prefix / 'share' / package / 'package.xml').is_file()
    prefixes = os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
    assert str(prefix) in prefixes, 'the tests run in the sourced workspace'


@pytest.mark.parametrize('package', PYTHON_PACKAGES)
def test_every_console_script_is_installed_where_ros2_run_looks(package):
    source = (REPO / package / 'setup.py').read_text()
    scripts = re.findall(r"'([\w-]+)\s*=\s*[\w.]+:\w+'", source)
    for exe in scripts:
        path = INSTALL / package / 'lib' / package / exe
        assert path.is_file() and os.access(path, os.X_OK), f'{exe} not installed at {path}'


@pytest.mark.parametrize('package', PYTHON_PACKAGES)
def test_config_and_launch_files_are_installed_under_share(package):
    for folder, pattern in (('config', '*.yaml'), ('launch', '*.launch.py')):
        for source in (REPO / package / folder).glob(pattern):
            installed = INSTALL / package / 'share' / package / folder / source.name
            assert installed.read_bytes() == source.read_bytes(), f'{source} not installed as {installed}'


def interface_files():
    return sorted(p.relative_to(REPO / 'softfd_msgs').as_posix()
                  for p in (REPO / 'softfd_msgs').glob('*/*') if p.suffix in ('.msg', '.srv'))


def test_cmakelists_lists_every_interface_file():
    cmake = (REPO / 'softfd_msgs' / 'CMakeLists.txt').read_text()
    listed = sorted(re.findall(r'"((?:msg|srv)/\w+\.(?:msg|srv))"', cmake))
    assert listed == interface_files()


def referenced_packages():
    """Packages named by a field type in any .msg or .srv file (``pkg/Type``)."""
    found = set()
    for rel in interface_files():
        for line in (REPO / 'softfd_msgs' / rel).read_text().splitlines():
            line = line.split('#', 1)[0].strip()
            match = re.match(r'(\w+)/\w+', line)
            if match:
                found.add(match.group(1))
    return found


def test_interface_dependencies_are_declared_in_manifest_and_cmake():
    used = referenced_packages()
    assert {'std_msgs', 'geometry_msgs', 'builtin_interfaces'} <= used
    assert used <= declared_dependencies('softfd_msgs')
    cmake = (REPO / 'softfd_msgs' / 'CMakeLists.txt').read_text()
    dependencies = re.search(r'DEPENDENCIES([^)]*)\)', cmake).group(1).split()
    assert used <= set(dependencies)
    for dep in used:
        assert f'find_package({dep} REQUIRED)' in cmake


# CPython 3.11's ast.parse can raise "AST constructor recursion depth mismatch" in a process whose
# recursion counter an earlier extension left off (python/cpython#106905; seen twice in CI, in two tests):
# every source file is parsed once, in a fresh interpreter.
_IMPORTS_SCRIPT = """
import ast, json, sys
from pathlib import Path
found = {}
for path in sys.argv[1:]:
    names = set()
    for node in ast.walk(ast.parse(Path(path).read_text(), filename=path)):
        if isinstance(node, ast.Import):
            names.update(alias.name.split('.')[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names.add(node.module.split('.')[0])
    found[path] = sorted(names)
print(json.dumps(found))
"""


@functools.cache
def module_imports() -> dict:
    """{path: set of the top-level modules it imports} for every module of the Python packages."""
    paths = [str(path) for package in PYTHON_PACKAGES for path in sorted((REPO / package / package).rglob('*.py'))]
    result = subprocess.run([sys.executable, '-c', _IMPORTS_SCRIPT, *paths], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    return {Path(path): set(names) for path, names in json.loads(result.stdout).items()}


def imported_modules(package):
    names = set().union(*(found for path, found in module_imports().items() if path.is_relative_to(REPO / package)))
    return names - set(sys.stdlib_module_names) - {package}


def pinned_requirements():
    pins = {}
    for line in (REPO / 'requirements.in').read_text().splitlines():
        line = line.split('#', 1)[0].strip()
        if line:
            name, version = line.split('==')
            pins[name.lower()] = version
    return pins


@pytest.mark.parametrize('package', PYTHON_PACKAGES)
def test_every_import_is_a_declared_dependency(package):
    declared = declared_dependencies(package)
    pinned = pinned_requirements()
    for module in sorted(imported_modules(package)):
        if module in PIP_ONLY:
            assert PIP_ONLY[module] in pinned, f'{package} imports {module}: pin it in requirements.in'
            continue
        key = ROSDEP_KEYS.get(module, module)
        assert key in declared, f'{package} imports {module} but package.xml does not declare {key}'


def test_lock_pins_every_top_level_requirement_at_the_same_version():
    lock = {}
    for line in (REPO / 'requirements.txt').read_text().splitlines():
        if line and not line.startswith('#'):
            name, version = line.split('==')
            lock[re.sub(r'[-_.]+', '-', name.lower())] = version
    for name, version in pinned_requirements().items():
        assert lock.get(re.sub(r'[-_.]+', '-', name)) == version, name


def test_core_modules_do_not_import_rclpy():
    """Cores are plain numpy/scipy; only nodes (``*_node.py``) and ROS glue (``ros_*.py``) touch rclpy."""
    offenders = [str(path) for path, names in module_imports().items()
                 if 'rclpy' in names and not (path.name.endswith('_node.py') or path.name.startswith('ros_'))]
    assert not offenders, f'these import rclpy but are neither *_node.py nor ros_*.py modules: {offenders}'
