"""
Every third-party import of the package is a declared dependency (issue 12).

``package.xml`` must name a rosdep key for each import that has one (ROS
packages by their package name, Python libraries by the key of rosdistro's
``rosdep/python.yaml``), and ``setup.py`` ``install_requires`` the pip
distribution of each library a pip install needs. A new import without a
mapping here fails the test: decide its key, then add it.
"""

from __future__ import annotations

import ast
from pathlib import Path
import sys
import xml.etree.ElementTree as ET

REPO = Path(__file__).resolve().parents[3]

# ROS packages imported as Python modules: the same name in package.xml
ROS_PACKAGES = {'rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'geometry_msgs',
                'nav_msgs', 'trajectory_msgs', 'rosgraph_msgs', 'diagnostic_msgs',
                'lifecycle_msgs'}
# Python module -> (rosdep key, pip distribution); the keys were checked in
# ros/rosdistro rosdep/python.yaml (commit 000730dc5f91): python3-numpy,
# python3-yaml, python3-matplotlib exist; no key installs rosbags (no
# python3-rosbags, no rosbags-pip), so it is pip only.
LIBRARIES: dict[str, tuple[str | None, str]] = {
    'numpy': ('python3-numpy', 'numpy'),
    'yaml': ('python3-yaml', 'PyYAML'),
    'matplotlib': ('python3-matplotlib', 'matplotlib'),
    'rosbags': (None, 'rosbags'),
}
VERIFIED_ROSDEP_KEYS = {'python3-numpy', 'python3-yaml', 'python3-matplotlib',
                        'python3-pytest'}
# imported only by an optional feature, from an extra of setup.py
OPTIONAL = {'cma': 'tune', 'mujoco': 'physical'}


def third_party_imports(root: Path) -> dict[str, set[str]]:
    """Top-level module -> files importing it (absolute imports, not stdlib, not ours)."""
    out: dict[str, set[str]] = {}
    for path in sorted(root.rglob('*.py')):
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            for name in names:
                top = name.split('.')[0]
                if top in sys.stdlib_module_names or top in ('smc_tracker', '__future__'):
                    continue
                out.setdefault(top, set()).add(str(path.relative_to(root)))
    return out


def package_deps(xml_path: Path) -> dict[str, set[str]]:
    """Dependency tag -> names in package.xml."""
    root = ET.parse(xml_path).getroot()
    out: dict[str, set[str]] = {}
    for el in root:
        if el.tag.endswith('depend') and el.text:
            out.setdefault(el.tag, set()).add(el.text.strip())
    return out


def setup_requires(setup_py: Path) -> tuple[set[str], dict[str, set[str]]]:
    """Return the distributions of ``install_requires`` and of each extra of ``setup.py``."""
    tree = ast.parse(setup_py.read_text())
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call)
                and getattr(n.func, 'id', '') == 'setup')
    kw = {k.arg: k.value for k in call.keywords}

    def dist(req: str) -> str:
        for sep in '<>=![; ':
            req = req.split(sep)[0]
        return req.strip()
    install = {dist(r) for r in ast.literal_eval(kw['install_requires'])}
    extras = {k: {dist(r) for r in v} for k, v in ast.literal_eval(kw['extras_require']).items()}
    return install, extras


def test_every_import_is_declared() -> None:
    imports = third_party_imports(REPO / 'smc_tracker')
    deps = package_deps(REPO / 'package.xml')
    run = deps.get('exec_depend', set()) | deps.get('depend', set())
    install, extras = setup_requires(REPO / 'setup.py')
    unmapped = {m: f for m, f in imports.items()
                if m not in ROS_PACKAGES and m not in LIBRARIES and m not in OPTIONAL}
    assert not unmapped, f'imports without a declared dependency (add a mapping): {unmapped}'
    for mod, files in imports.items():
        if mod in ROS_PACKAGES:
            assert mod in run, f'{mod} (imported by {sorted(files)}) is not in package.xml'
        elif mod in LIBRARIES:
            key, pip = LIBRARIES[mod]
            if key is not None:
                assert key in run, f'{mod}: rosdep key {key} is not in package.xml'
            assert pip in install, f'{mod}: {pip} is not in setup.py install_requires'
        else:
            assert OPTIONAL[mod] in extras and mod in extras[OPTIONAL[mod]], mod
    # the ROS packages come from the 'ros' extra on a machine without ROS
    assert extras.get('ros'), 'setup.py needs the ros extra (rclpy and the interfaces)'


def test_package_xml_names_only_real_keys() -> None:
    deps = package_deps(REPO / 'package.xml')
    names = set().union(*deps.values())
    python_keys = {n for n in names if n.startswith('python3-')}
    assert python_keys <= VERIFIED_ROSDEP_KEYS, python_keys - VERIFIED_ROSDEP_KEYS
    imports = third_party_imports(REPO / 'smc_tracker')
    ros_deps = {n for n in names if not n.startswith(('python3-', 'ament_'))}
    assert ros_deps <= ROS_PACKAGES, ros_deps - ROS_PACKAGES
    # nothing declared that nothing imports
    assert ros_deps <= set(imports), ros_deps - set(imports)


def test_the_scan_finds_a_missing_dependency(tmp_path: Path) -> None:
    """The scan is not vacuous: an undeclared import shows up, stdlib and relative do not."""
    pkg = tmp_path / 'p'
    pkg.mkdir()
    (pkg / 'a.py').write_text('import os\nimport ruamel.yaml\nfrom numpy import pi\n'
                              'from . import b\n\n\ndef f():\n    import cma\n')
    found = third_party_imports(pkg)
    assert set(found) == {'ruamel', 'numpy', 'cma'}
    assert 'ruamel' not in LIBRARIES and 'ruamel' not in ROS_PACKAGES
