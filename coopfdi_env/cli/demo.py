"""``coopfdi demo``: one seeded episode with both FDI layers, as a video, a probability plot, a frame and a summary."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

SENSOR_MAGNITUDES = {"sonar_offset": 0.3, "compass_offset": 5.0, "sonar_stuck": 1.0, "compass_stuck": 90.0}
"""The demo's default magnitude per sensor fault (m for the sonar, degrees for the compass)."""


def _video_writer(path: Path, fps: int):
    """A function opening an imageio writer for ``path`` (``.mp4``: H.264 through imageio-ffmpeg; ``.gif``: Pillow).

    Checks the suffix and that the codec is installed now, so that the demo fails before its episode.
    """
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise ValueError(f"--video: expected a path ending in .mp4 or .gif, got {str(path)!r}")
    try:
        import imageio.v2 as imageio
    except ImportError as err:
        raise ImportError("the demo video needs imageio: pip install 'coopfdi-env[render]'") from err
    if suffix == ".gif":
        try:
            import PIL  # noqa: F401
        except ImportError as err:
            raise ImportError(f"{path.name}: a .gif needs Pillow: pip install pillow (or give an .mp4 path)") from err
        return lambda: imageio.get_writer(path, mode="I", duration=1000.0 / fps, loop=0)
    try:
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError) as err:
        raise ImportError(
            f"{path.name}: an .mp4 needs the ffmpeg codec of imageio-ffmpeg: pip install imageio-ffmpeg "
            "(or give a .gif path)"
        ) from err
    # macro_block_size=2: H.264 needs even sides, the frames have them; no rescaling.
    return lambda: imageio.get_writer(path, fps=fps, codec="libx264", quality=8, macro_block_size=2)


class _DemoLog:
    """What the demo keeps of an episode: each robot's layer-1 trace and the diagnosis events."""

    def __init__(self, agents: list[str]):
        self.agents = agents
        self.t_s: list[float] = []
        self.probabilities = {a: [] for a in agents}
        self.probe = {a: [] for a in agents}
        self.state: dict[str, dict] = {}
        self.timeline: list[tuple[float, str, str]] = []  # (t_s, agent, what changed)
        self.plot_events = {a: [] for a in agents}  # (t_s, label) marked on the probability plot
        self.first: dict[tuple[str, str], float] = {}  # (agent, what) -> first time

    def note(self, t_s: float, infos: dict) -> bool:
        """Record one step's infos; True if a diagnosis changed."""
        self.t_s.append(t_s)
        changed = False
        for a in self.agents:
            c, k = infos[a]["fdi"]["continuous"], infos[a]["fdi"]["cooperative"]
            self.probabilities[a].append([round(float(p), 6) for p in c["probabilities"]])
            self.probe[a].append(c["probe"])
            now = {"detected": c["detected"], "probe": c["probe"], "isolated": c["isolated"]}
            for sensor, status in k.items():
                now[sensor] = (status["status"], status["kind"])
            before = self.state.get(a)
            self.state[a] = now
            if before is None:
                continue
            for key, value in now.items():
                if value == before[key]:
                    continue
                changed = True
                if key in ("sonar", "compass"):
                    text = f"layer 2: {key} {value[0]}" + (f", {value[1]}" if value[1] else "")
                    if value[0] == "faulty":
                        self.plot_events[a].append((t_s, f"L2 {key} faulty"))
                        self.first.setdefault((a, f"{key}_faulty"), t_s)
                elif key == "detected":
                    text = "layer 1: alarm" if value else "layer 1: alarm cleared"
                    if value:
                        self.plot_events[a].append((t_s, "detected"))
                        self.first.setdefault((a, "detected"), t_s)
                elif key == "probe":
                    text = f"layer 1: probe {value}"
                    if value != "idle" and value != "confirmed":
                        self.plot_events[a].append((t_s, f"probe {value}"))
                else:
                    text = f"layer 1: isolated {value}"
                    self.plot_events[a].append((t_s, f"isolated {value}"))
                    self.first.setdefault((a, "isolated"), t_s)
                self.timeline.append((round(t_s, 3), a, text))
        return changed


def cmd_demo(args: argparse.Namespace) -> int:
    """One seeded episode of the benchmark with both FDI layers on: a video, a plot, a frame, a summary.

    robot_1 gets an actuator fault for layer 1 (ContinuousFDI, virtual-bumper probe "auto"),
    robot_2 a sensor fault for layer 2 (CooperativeFDI); the team meets pair after pair
    (MeetingPolicy). Written to --out: the episode as a video (--video, .mp4 or .gif), each
    robot's eight hypothesis probabilities over time (probabilities.png), the frame of the first
    moment both faults stand diagnosed (frame.png; a meeting in progress if one follows), and
    summary.json.
    """
    import coopfdi_env
    from coopfdi_env.control.meeting import MeetingPolicy
    from coopfdi_env.runner.common import pyplot
    from coopfdi_env.runner.figures import plot_probabilities
    from coopfdi_env.sim.render import save_png
    from coopfdi_env.sim.scene import fault_label, judge
    from coopfdi_env.wrappers import ContinuousFDI, CooperativeFDI, find_diagnoser, find_layer
    from coopfdi_env.wrappers.continuous import ContinuousLayer
    from coopfdi_env.wrappers.cooperative import CooperativeLayer

    out = Path(args.out)
    video = Path(args.video) if args.video else out / "demo.mp4"
    faults = [{"agent": "robot_1", "fault": args.fault, "onset_s": args.onset_s}]
    if args.magnitude is not None:
        faults[0]["magnitude"] = args.magnitude
    if args.sensor_fault != "none":
        magnitude = SENSOR_MAGNITUDES[args.sensor_fault] if args.sensor_magnitude is None else args.sensor_magnitude
        faults.append(
            {"agent": "robot_2", "fault": args.sensor_fault, "onset_s": args.sensor_onset_s, "magnitude": magnitude}
        )
    plt = pyplot()  # before the episode: a missing matplotlib or codec fails at once
    core = coopfdi_env.parallel_env(plant=args.plant, render_mode="rgb_array", max_cycles=args.steps)
    open_writer = _video_writer(video, core.metadata["render_fps"])
    env = ContinuousFDI(CooperativeFDI(core), probe="auto")
    diag = find_diagnoser(env)
    policy = MeetingPolicy(
        len(env.possible_agents),
        done=lambda i, j: any(set(m.robots) == {i, j} for m in diag.last_meetings),
        seed=args.seed,
    )
    obs, infos = env.reset(seed=args.seed, options={"faults": faults})  # checks the faults
    sim, agents = env.unwrapped.sim, list(env.possible_agents)
    truth = {a: infos[a]["truth"] for a in agents}
    out.mkdir(parents=True, exist_ok=True)
    video.parent.mkdir(parents=True, exist_ok=True)
    log = _DemoLog(agents)
    log.note(0.0, infos)

    layers = [find_layer(env, ContinuousLayer), find_layer(env, CooperativeLayer)]

    def verdicts(i: int) -> dict[str, str | None]:  # what each layer names for robot i, as the frames show it
        return {view.name: view.robots[i].verdict for view in (layer.overlay() for layer in layers)}

    def settled() -> bool:  # every active fault named right by some layer
        active = [sim.active_fault(i) for i in range(len(agents))]
        return any(f is not None for f in active) and all(
            f is None or any(judge(v, f) == "right" for v in verdicts(i).values()) for i, f in enumerate(active)
        )

    # The frame to keep: the latest diagnosis change until every active fault stands diagnosed
    # right, then the first frame after that with a meeting under way (if any); the last frame
    # if no diagnosis ever changed.
    writer = open_writer()
    n_frames, frame, frame_t, frame_state = 0, None, 0.0, "unchanged"
    try:
        image = env.render()
        writer.append_data(image)
        n_frames += 1
        while env.agents:
            obs, _, _, _, infos = env.step(policy(obs))
            changed = log.note(sim.time_s, infos)
            image = env.render()
            writer.append_data(image)
            n_frames += 1
            if frame_state in ("unchanged", "changed") and changed:
                frame, frame_t = image, sim.time_s
                frame_state = "settled" if settled() else "changed"
            elif frame_state == "settled" and diag.active_meetings:
                frame, frame_t, frame_state = image, sim.time_s, "met"
    finally:
        writer.close()
        env.close()
    if frame is None:
        frame, frame_t = image, sim.time_s
    save_png(frame, out / "frame.png")

    traces = []
    for a in agents:
        tr = truth[a]
        title = f"{a}: truth {fault_label(tr['fault'], tr['magnitude'])}"
        if tr["onset_s"] is not None:
            title += f" from {tr['onset_s']:.1f} s"
        named = verdicts(agents.index(a))
        title += f"; layer 1 isolated {named['layer 1'] or 'nothing'}"
        if named["layer 2"] is not None:
            title += f"; layer 2 found {named['layer 2']}"
        traces.append(
            {
                "t_s": log.t_s,
                "probabilities": log.probabilities[a],
                "probe": log.probe[a],
                "onset_s": tr["onset_s"],
                "events": log.plot_events[a],
                "title": title,
            }
        )
    plot_probabilities(
        plt,
        traces,
        f"coopfdi demo: layer-1 hypothesis probabilities, seed {args.seed}, {args.plant} plant",
        out / "probabilities.png",
        window_s=None,
    )

    robots = {}
    for a in agents:
        state, tr = log.state[a], truth[a]
        active = sim.active_fault(agents.index(a))
        robots[a] = {
            "truth": {"fault": tr["fault"], "onset_s": tr["onset_s"], "magnitude": tr["magnitude"]},
            "layer1": {
                "detected_s": log.first.get((a, "detected")),
                "isolated": state["isolated"],
                "isolated_s": log.first.get((a, "isolated")),
                "probe": state["probe"],
                "final_probabilities": log.probabilities[a][-1],
            },
            "layer2": {
                sensor: {
                    "status": state[sensor][0],
                    "kind": state[sensor][1],
                    "faulty_s": log.first.get((a, f"{sensor}_faulty")),
                }
                for sensor in ("sonar", "compass")
            },
            "verdicts": {
                layer: {"named": v, "judged": judge(v, active)} for layer, v in verdicts(agents.index(a)).items()
            },
        }
    summary = {
        "seed": args.seed,
        "plant": args.plant,
        "steps": sim.step_count,
        "time_s": round(sim.time_s, 3),
        "faults": faults,
        "files": {
            "video": str(video),
            "plot": str(out / "probabilities.png"),
            "frame": str(out / "frame.png"),
            "summary": str(out / "summary.json"),
        },
        "video": {"frames": n_frames, "fps": env.metadata["render_fps"], "size_px": [frame.shape[1], frame.shape[0]]},
        "frame_time_s": round(frame_t, 3),
        "meetings": [{"robots": list(m.robots), "end_s": round((m.end_step + 1) * sim.dt_s, 3)} for m in diag.meetings],
        "robots": robots,
        "timeline": log.timeline,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))

    print(
        f"coopfdi demo: seed {args.seed}, {args.plant} plant, {sim.step_count} steps ({summary['time_s']} s), "
        f"{len(diag.meetings)} meetings"
    )
    print(f"{'robot':8s} {'truth':34s} {'layer 1':28s} {'layer 2'}")
    for a, r in robots.items():
        tr = r["truth"]
        truth_text = fault_label(tr["fault"], tr["magnitude"]) + (
            f" @{tr['onset_s']:.1f}s" if tr["onset_s"] is not None else ""
        )
        l1 = r["layer1"]
        l1_text = f"{l1['isolated']} @{l1['isolated_s']:.1f}s" if l1["isolated"] else f"none (probe {l1['probe']})"
        l2_text = ", ".join(
            f"{s} {v['status']}" + (f" ({v['kind']})" if v["kind"] else "") for s, v in r["layer2"].items()
        )
        print(f"{a:8s} {truth_text:34s} {l1_text:28s} {l2_text}")
    print(
        f"wrote {video} ({n_frames} frames), {out / 'probabilities.png'}, {out / 'frame.png'} "
        f"(t = {summary['frame_time_s']} s), {out / 'summary.json'}"
    )
    return 0
