"""Pictures of Diagrams. A run's picture is its logical diagram (`logical_graph`): the
blocks a control engineer draws (trajectory, outer loop, attitude law, allocation,
actuators, rigid body, sensors, noise, estimator) and the signals between them, the same on
both engines: a system that stands for several (a vehicle block, the fast engine's fused
inner loop) says what it stands for (`logical_parts`), loggers are left out and plumbing
(holds, multiplexers) is looked through. Graphviz' `dot` lays it out (`diagram.svg`,
`diagram.png`) where it is installed; otherwise matplotlib draws the same graph as boxes in
signal-flow order. `diagram.drake.dot` keeps Drake's own Graphviz text of every system."""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass, field

from cvdrake.diagrams.results import atomic_write, write_text

__all__ = ["LogicalParts", "draw_diagram", "logical_dot", "logical_graph",
           "noise_label", "noise_node", "system_label", "wrapped", "write_diagram_pictures"]


@dataclass
class LogicalParts:
    """What one system stands for in a logical diagram: `nodes` (id -> label), `edges`
    ((from id, to id, signal) triples), where its input and output ports go (`inputs`,
    `outputs`: port name -> node id; a port not named goes to `default`), and `groups`
    (node id -> the box drawn around it, e.g. "vehicle quadrotor")."""

    nodes: dict
    edges: list
    default: str
    inputs: dict = field(default_factory=dict)
    outputs: dict = field(default_factory=dict)
    groups: dict = field(default_factory=dict)

    def input_node(self, port: str) -> str:
        """The node the input port `port` goes to."""
        return self.inputs.get(port, self.default)

    def output_node(self, port: str) -> str:
        """The node the output port `port` comes from."""
        return self.outputs.get(port, self.default)


_LOGGERS = ("VectorLogSink", "KernelLogSink")
_PLUMBING = ("ZeroOrderHold", "Multiplexer", "Demultiplexer", "PassThrough", "Concatenate",
             "MatrixGain", "Gain")
_NOISE_PARTS = ("_random", "_sigma", "_bound", "_held")


def _kind(system) -> str:
    """The class name of a system without Drake's template suffix."""
    return type(system).__name__.split("_")[0]


def noise_node(name: str) -> str | None:
    """The logical node of a noise source's part ("imu_random" -> "imu noise"), or None."""
    for suffix in _NOISE_PARTS:
        if name.endswith(suffix):
            return f"{name[:-len(suffix)]} noise"
    return None


def noise_label(node: str) -> str:
    """The label of a noise node ("imu noise" -> "IMU" over "noise")."""
    sensor = node[:-len(" noise")]
    return {"imu": "IMU", "ips": "IPS", "motor_speeds": "motor speed"}.get(
        sensor, sensor.replace("_", " ")) + "\nnoise"


def wrapped(text: str, width: int = 28) -> str:
    """`text` broken into lines of about `width` characters (a block's label)."""
    lines, line = [], ""
    for word in text.split():
        if line and len(line) + 1 + len(word) > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}".strip()
    return "\n".join(lines + [line])


def system_label(name: str, system) -> str:
    """A block's label: its name in words and, where it says more, its class."""
    words, kind = name.replace("_", " "), _kind(system)
    return words if kind == "Diagram" or kind.lower() in words.replace(" ", "") else \
        f"{words}\n{kind}"


def logical_graph(diagram):
    """(nodes, edges, groups) of the logical diagram of `diagram`'s top level: nodes an
    ordered {id: label}, edges [(from, to, signals)] (one per pair, the signals' names
    joined), groups {id: box}. See the module doc."""
    nodes, groups, wires = {}, {}, []
    parts_of, through = {}, set()
    for system in diagram.GetSystems():
        name = system.get_name()
        if _kind(system) in _LOGGERS or name.startswith("log_"):
            continue
        parts = system.logical_parts() if hasattr(system, "logical_parts") else None
        noise = noise_node(name)
        if parts is None and noise is None and _kind(system) in _PLUMBING:
            through.add(id(system))
            continue
        if parts is None:
            node = noise or name
            parts = LogicalParts({node: noise_label(node) if noise else
                                  system_label(name, system)}, [], node)
        parts_of[id(system)] = parts
        for node, label in parts.nodes.items():
            nodes.setdefault(node, label)
        for node, group in parts.groups.items():
            groups.setdefault(node, group)
        wires += [(a, b, signal) for a, b, signal in parts.edges]
    connections = {}
    for (dst, in_index), (src, out_index) in diagram.connection_map().items():
        connections.setdefault(id(dst), []).append((int(in_index), src, int(out_index)))

    def sources(system, out_index):
        """(node, signal) pairs feeding `system`'s output `out_index`, plumbing looked
        through to the blocks behind it."""
        if id(system) not in through:
            port = system.get_output_port(out_index).get_name()
            return [(parts_of[id(system)].output_node(port), port)]
        return [found for _, src, k in connections.get(id(system), [])
                if id(src) in parts_of or id(src) in through for found in sources(src, k)]

    for system in diagram.GetSystems():
        if id(system) not in parts_of:
            continue
        for in_index, src, out_index in connections.get(id(system), []):
            if id(src) not in parts_of and id(src) not in through:
                continue
            target = parts_of[id(system)].input_node(
                system.get_input_port(in_index).get_name())
            wires += [(node, target, signal) for node, signal in sources(src, out_index)]
    edges = {}
    for a, b, signal in wires:
        signal = "noise" if a.endswith(" noise") else signal
        if a != b and a in nodes and b in nodes:
            edges.setdefault((a, b), [])
            if signal not in edges[(a, b)]:
                edges[(a, b)].append(signal)
    return ({node: nodes[node] for node in sorted(nodes)},  # one order on both engines
            sorted((a, b, ", ".join(s)) for (a, b), s in edges.items()), groups)


def _quoted(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def logical_dot(diagram, title: str | None = None) -> str:
    """Graphviz text of `logical_graph(diagram)`: left to right, the groups as boxes."""
    nodes, edges, groups = logical_graph(diagram)
    out = ["digraph logical {", "  rankdir=LR; newrank=true; nodesep=0.35; ranksep=0.5;",
           f"  label={_quoted(title or diagram.get_name() or 'diagram')}; labelloc=t;",
           '  fontname="Helvetica"; fontsize=14;',
           '  node [shape=box, style="rounded,filled", fillcolor="#eef4fb", color="#335577",'
           ' fontname="Helvetica", fontsize=11];',
           '  edge [color="#555555", fontname="Helvetica", fontsize=9, fontcolor="#444444"];']
    boxes = {}
    for node in nodes:
        boxes.setdefault(groups.get(node), []).append(node)
    for k, (group, members) in enumerate(boxes.items()):
        indent = "  " if group is None else "    "
        if group is not None:
            out += [f"  subgraph cluster_{k} {{", f"    label={_quoted(group)};",
                    '    style="rounded"; color="#99aabb"; fontsize=11;']
        for node in members:
            fill = ', fillcolor="#fdf3e1"' if node.endswith(" noise") else ""
            out.append(f"{indent}{_quoted(node)} [label={_quoted(nodes[node])}{fill}];")
        if group is not None:
            out.append("  }")
    for a, b, signal in edges:
        # a wire out of a box (the sensors' feedback) leaves the left-to-right order alone
        back = groups.get(a) is not None and groups.get(a) != groups.get(b)
        out.append(f"  {_quoted(a)} -> {_quoted(b)} [label={_quoted(signal)}"
                   + (', constraint=false, style="dashed"' if back else "") + "];")
    return "\n".join(out + ["}"]) + "\n"


def _layers(names, edges):
    succ = {n: [] for n in names}
    for a, b, _ in edges:
        succ[a].append(b)
    has_pred = {b for _, b, _ in edges}
    order, state, back = [], {}, set()

    def visit(n):
        state[n] = 1
        for m in succ[n]:
            if state.get(m) == 1:
                back.add((n, m))
            elif m not in state:
                visit(m)
        state[n] = 2
        order.append(n)

    for n in [n for n in names if n not in has_pred] + names:
        if n not in state:
            visit(n)
    layer = {n: 0 for n in names}
    for n in reversed(order):
        for m in succ[n]:
            if (n, m) not in back:
                layer[m] = max(layer[m], layer[n] + 1)
    return layer, back


def draw_diagram(diagram, path: str, title: str | None = None):
    """Save a PNG of the logical diagram of `diagram` (`logical_graph`) to `path`, drawn
    with matplotlib: the picture where Graphviz is not installed."""
    from matplotlib.patches import FancyBboxPatch

    from cvdrake.diagrams.plotting import plt

    labels, edges, _ = logical_graph(diagram)
    names = list(labels)
    layer, back = _layers(names, edges)
    columns: dict[int, list[str]] = {}
    for n in names:
        columns.setdefault(layer[n], []).append(n)
    pos = {}
    for col, members in columns.items():
        for row, n in enumerate(members):
            pos[n] = (col * 3.2, -row * 1.6 + 0.8 * (len(members) - 1))
    width = 3.2 * (max(columns) + 1) + 1
    height = 1.6 * max(len(m) for m in columns.values()) + 2
    fig, ax = plt.subplots(figsize=(max(6, width * 1.1), max(3, height)))
    for n, (x, y) in pos.items():
        noise = n.endswith(" noise")
        box = FancyBboxPatch((x - 1.2, y - 0.35), 2.4, 0.7,
                             boxstyle="round,pad=0.05,rounding_size=0.3",
                             fc="#fdf3e1" if noise else "#eef4fb", ec="#335577")
        ax.add_patch(box)
        ax.text(x, y, labels[n], ha="center", va="center", fontsize=7)
    for a, b, label in edges:
        (xa, ya), (xb, yb) = pos[a], pos[b]
        if (a, b) in back or xb <= xa:
            style = "arc3,rad=0.4"
        else:
            style = "arc3,rad=0.0"
        ax.annotate("", xy=(xb - 1.25, yb), xytext=(xa + 1.25, ya),
                    arrowprops=dict(arrowstyle="->", color="#555555", connectionstyle=style))
        ax.text((xa + xb) / 2, (ya + yb) / 2 + 0.12, label, ha="center", fontsize=6,
                color="#444444")
    ax.set_xlim(-1.6, width - 0.4)
    ax.set_ylim(min(y for _, y in pos.values()) - 1.2, max(y for _, y in pos.values()) + 1.2)
    ax.axis("off")
    ax.set_title(title or diagram.get_name() or "diagram", fontsize=10)
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=110, format="png")
    finally:
        plt.close(fig)


def write_diagram_pictures(diagram, stem: str, title: str | None = None) -> list[str]:
    """Write the logical diagram of `diagram` as `stem.dot` (Graphviz text), `stem.svg` and
    `stem.png` laid out by `dot` where it is installed, else `stem.png` drawn by
    `draw_diagram`; and Drake's own Graphviz text as `stem.drake.dot`. Each file is written
    atomically (`cvdrake.diagrams.results.atomic_write`). Returns the paths written."""
    write_text(stem + ".drake.dot", diagram.GetGraphvizString(max_depth=2))
    write_text(stem + ".dot", logical_dot(diagram, title))
    written = [stem + ".dot", stem + ".drake.dot"]
    dot = shutil.which("dot")
    for kind in ("svg", "png") if dot else ():
        atomic_write(f"{stem}.{kind}", lambda tmp, kind=kind: subprocess.run(
            [dot, f"-T{kind}", "-Gdpi=96", stem + ".dot", "-o", tmp], check=True,
            capture_output=True, timeout=60))
        written.append(f"{stem}.{kind}")
    if not dot:
        atomic_write(stem + ".png", lambda tmp: draw_diagram(diagram, tmp, title))
        written.append(stem + ".png")
    return written
