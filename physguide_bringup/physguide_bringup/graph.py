"""The node-graph description shared by ``physguide run`` and the launch files (ROS-free).

A graph file is YAML with one ``graph`` block and, per node, the usual
``ros__parameters`` block that ``ros2 launch`` and ``--params-file`` know::

    graph:
      name: replay                 # free text, for logs
      namespace: ""                # optional namespace for every node
      stop_when_finished: [bag_player]   # optional: stop the graph once these nodes finish
      drain_s: 1.0                 # seconds the others keep running after that
      drain_max_s: 60.0            # ... or while a node is still busy (its queue not empty), up to this
      nodes:
        - name: bag_player         # node name (unique)
          executable: bag_player   # see physguide_bringup.registry.NODES
          remappings: {}           # from: to, as in a launch file
    bag_player:
      ros__parameters:
        bag: sample/keypoints

Parameter blocks are matched to nodes by node name; a block for a node that
is not in the graph is an error (it is almost always a typo).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import yaml

from .registry import NODES, UnknownExecutableError, lookup

_SCALARS = (bool, int, float, str)


class GraphConfigError(ValueError):
    """The graph YAML is malformed; the message says where and what to change."""


@dataclass(frozen=True)
class NodeEntry:
    """One node of the graph."""

    name: str                                  #: node name
    executable: str                            #: registry key / console script
    package: str                               #: ROS package of the executable
    parameters: dict[str, Any] = field(default_factory=dict)   #: ros__parameters of this node
    remappings: dict[str, str] = field(default_factory=dict)   #: topic remappings from: to


@dataclass(frozen=True)
class GraphConfig:
    """A validated graph."""

    name: str
    namespace: str
    nodes: tuple[NodeEntry, ...]
    stop_when_finished: tuple[str, ...] = ()
    drain_s: float = 1.0
    source: str = '<memory>'
    drain_max_s: float = 60.0     #: the drain waits for busy nodes up to this long (both run modes)

    def node(self, name: str) -> NodeEntry:
        for entry in self.nodes:
            if entry.name == name:
                return entry
        raise KeyError(name)

    def with_overrides(self, overrides: Mapping[str, Any]) -> 'GraphConfig':
        """A copy with ``{'node.param': value}`` overrides applied (``--param`` on the CLI)."""
        nodes = {e.name: dict(e.parameters) for e in self.nodes}
        for key, value in overrides.items():
            node, sep, param = key.partition('.')
            if not sep or not param:
                raise GraphConfigError(f'override {key!r}: expected <node>.<parameter>=<value>')
            if node not in nodes:
                raise GraphConfigError(
                    f'override {key!r}: no node {node!r} in the graph (nodes: {", ".join(nodes)})')
            nodes[node][param] = _check_value(value, f'override {key}')
        new = tuple(NodeEntry(e.name, e.executable, e.package, nodes[e.name], dict(e.remappings))
                    for e in self.nodes)
        return GraphConfig(self.name, self.namespace, new, self.stop_when_finished,
                           self.drain_s, self.source, self.drain_max_s)

    def params_file_dict(self, name: str) -> dict[str, Any]:
        """The ``{node: {ros__parameters: ...}}`` dict for one node (``--params-file``)."""
        entry = self.node(name)
        key = f'/{self.namespace.strip("/")}/{name}' if self.namespace.strip('/') else name
        return {key: {'ros__parameters': dict(entry.parameters)}}


def _check_value(value: Any, where: str) -> Any:
    if isinstance(value, _SCALARS):
        return value
    if isinstance(value, list):
        if not value:
            raise GraphConfigError(
                f'{where}: empty lists have no ROS parameter type; leave the parameter out instead')
        kinds = {type(v) for v in value}
        if not all(isinstance(v, _SCALARS) for v in value):
            raise GraphConfigError(f'{where}: lists may hold only numbers, booleans or strings')
        if len(kinds - {int, float}) > 0 and len(kinds) > 1:
            raise GraphConfigError(f'{where}: a list must hold values of one type, got {sorted(k.__name__ for k in kinds)}')
        if kinds == {int, float}:
            return [float(v) for v in value]
        return value
    raise GraphConfigError(
        f'{where}: unsupported value {value!r} (use a number, boolean, string or a flat list of them)')


def parse_graph(data: Any, source: str = '<memory>') -> GraphConfig:
    """Validate a loaded YAML document and return the graph; raises :class:`GraphConfigError`."""
    if not isinstance(data, dict):
        raise GraphConfigError(f'{source}: expected a mapping at the top level, got {type(data).__name__}')
    if 'graph' not in data:
        raise GraphConfigError(f'{source}: missing the "graph:" block (see physguide_bringup/config/graph.yaml)')
    g = data['graph']
    if not isinstance(g, dict):
        raise GraphConfigError(f'{source}: "graph" must be a mapping')
    unknown = set(g) - {'name', 'namespace', 'nodes', 'stop_when_finished', 'drain_s', 'drain_max_s'}
    if unknown:
        raise GraphConfigError(f'{source}: unknown keys in "graph": {", ".join(sorted(unknown))}')
    nodes_raw = g.get('nodes')
    if not isinstance(nodes_raw, list) or not nodes_raw:
        raise GraphConfigError(f'{source}: "graph.nodes" must be a non-empty list of nodes')

    param_blocks: dict[str, dict] = {}
    for key, block in data.items():
        if key == 'graph':
            continue
        name = str(key).strip('/').split('/')[-1]
        if not isinstance(block, dict) or 'ros__parameters' not in block:
            raise GraphConfigError(f'{source}: block {key!r} must hold "ros__parameters:"')
        params = block['ros__parameters'] or {}
        if not isinstance(params, dict):
            raise GraphConfigError(f'{source}: {key}.ros__parameters must be a mapping')
        param_blocks[name] = {p: _check_value(v, f'{source}: {key}.{p}') for p, v in params.items()}

    entries = []
    seen = set()
    for i, raw in enumerate(nodes_raw):
        where = f'{source}: graph.nodes[{i}]'
        if not isinstance(raw, dict):
            raise GraphConfigError(f'{where}: each node must be a mapping with name and executable')
        bad = set(raw) - {'name', 'executable', 'package', 'remappings'}
        if bad:
            raise GraphConfigError(f'{where}: unknown keys {", ".join(sorted(bad))}')
        exe = raw.get('executable')
        if not isinstance(exe, str):
            raise GraphConfigError(f'{where}: missing "executable" (one of: {", ".join(sorted(NODES))})')
        try:
            spec = lookup(exe)
        except UnknownExecutableError as err:
            raise GraphConfigError(f'{where}: {err}') from None
        name = raw.get('name', exe)
        if not isinstance(name, str) or not name.replace('_', 'a').isalnum() or name[0].isdigit():
            raise GraphConfigError(f'{where}: invalid node name {name!r} (letters, digits, underscores)')
        if name in seen:
            raise GraphConfigError(f'{where}: duplicate node name {name!r}')
        seen.add(name)
        pkg = raw.get('package', spec.package)
        if pkg != spec.package:
            raise GraphConfigError(f'{where}: executable {exe!r} belongs to package {spec.package!r}, not {pkg!r}')
        remaps = raw.get('remappings') or {}
        if not isinstance(remaps, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in remaps.items()):
            raise GraphConfigError(f'{where}: "remappings" must map topic names to topic names')
        entries.append(NodeEntry(name, exe, spec.package, param_blocks.pop(name, {}), dict(remaps)))

    if param_blocks:
        raise GraphConfigError(
            f'{source}: parameters given for nodes that are not in the graph: {", ".join(sorted(param_blocks))}')

    stop = g.get('stop_when_finished') or []
    if isinstance(stop, str):
        stop = [stop]
    if not isinstance(stop, list) or any(s not in seen for s in stop):
        raise GraphConfigError(f'{source}: "graph.stop_when_finished" must list node names of the graph')
    drain = g.get('drain_s', 1.0)
    if not isinstance(drain, (int, float)) or isinstance(drain, bool) or drain < 0:
        raise GraphConfigError(f'{source}: "graph.drain_s" must be a number >= 0')
    drain_max = g.get('drain_max_s', 60.0)
    if not isinstance(drain_max, (int, float)) or isinstance(drain_max, bool) or drain_max < drain:
        raise GraphConfigError(f'{source}: "graph.drain_max_s" must be a number >= drain_s')
    ns = g.get('namespace') or ''
    if not isinstance(ns, str):
        raise GraphConfigError(f'{source}: "graph.namespace" must be a string')
    return GraphConfig(str(g.get('name', Path(source).stem)), ns, tuple(entries),
                       tuple(stop), float(drain), source, float(drain_max))


def load_graph(path: str | Path) -> GraphConfig:
    """Read and validate a graph YAML file; raises :class:`GraphConfigError` on any problem."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise GraphConfigError(f'{path}: no such file') from None
    except OSError as err:
        raise GraphConfigError(f'{path}: cannot read: {err.strerror}') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        at = f' (line {mark.line + 1}, column {mark.column + 1})' if mark else ''
        problem = getattr(err, 'problem', None) or str(err)
        raise GraphConfigError(f'{path}: not valid YAML{at}: {problem}') from None
    return parse_graph(data, str(path))
