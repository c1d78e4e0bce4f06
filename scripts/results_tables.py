#!/usr/bin/python3
"""Formats docs/results.md and docs/performance.md from the runs scripts/make_results.sh made.

Usage: /usr/bin/python3 scripts/results_tables.py --work DIR --out DIR [--quick]

Each run is a folder WORK/TABLE/ROW.ROLE holding command.txt (the command, shell-quoted), status.txt (key=value
lines: rc, wall_s, commit, tree, cpu, cores, threads, load1), stdout.json (what the command printed) and, for a
fit or a bench with --out, out/ (what it wrote). WORK/TABLE/order lists the runs in the order they ran. Metrics
are read with the json module only: a fit's from its metrics.json, a bench's from its stdout (den bench frontier's
from its frontier.json). Standard library only.
"""
import argparse
import json
import os
import sys

SCRIPT = "scripts/make_results.sh"

# DiLiGenT objects: the label make_results.sh uses, the row's name, and the paper's DEN and ACLS PSNR (Kim & Lee
# 2022, Table 3; the paper has one ball, reported against both of ours).
OBJECTS = {
    "ball16": ("ball, 16-bit (pmsData)", 43.3, 38.9),
    "ball": ("ball, crop", 43.3, 38.9),
    "cat": ("cat, crop", 43.3, 43.1),
    "goblet": ("goblet, crop", 35.7, 36.7),
    "pot1": ("pot1, crop", 48.9, 45.8),
    "pot2": ("pot2, crop", 49.2, 45.6),
}
BASELINES = ["io", "dsc", "acls"]
# den bench epoch's parts, in the order an epoch's batch runs them, and what each is (examples/cli/bench_epoch.cpp).
EPOCH_PARTS = [
    ("gather", "batch gather"),
    ("hold_out", "light hold-out"),
    ("dm_forward", "DM forward"),
    ("encoder_forward", "encoder forward"),
    ("rp_loss_forward", "RP fused with the loss (its Eq. 11 gradients formed in the same pass)"),
    ("backward", "backward (the encoder's, and DM's)"),
    ("adam", "Adam step"),
    ("project", "projection"),
]


def fail(message):
    sys.exit("results_tables: " + message)


def parse_json_text(text, where):
    """The JSON document in text: the whole text, or else the last line (or run of lines) that parses as one
    object, so that a stray line of progress before it does not matter."""
    try:
        return json.loads(text)
    except ValueError:
        pass
    decoder = json.JSONDecoder()
    starts = [i for i in range(len(text)) if text[i] == "{" and (i == 0 or text[i - 1] == "\n")]
    for i in reversed(starts):
        try:
            value, _ = decoder.raw_decode(text, i)
            if isinstance(value, dict):
                return value
        except ValueError:
            continue
    fail("no JSON object in " + where)


def read_json(path):
    try:
        with open(path, encoding="utf-8") as f:
            return parse_json_text(f.read(), path)
    except OSError as e:
        fail("cannot read %s: %s" % (path, e.strerror))


class Run:
    """One command of make_results.sh: its command line, status and printed JSON."""

    def __init__(self, folder):
        self.folder = folder
        self.name = os.path.basename(folder)
        self.row, self.role = self.name.rsplit(".", 1)
        with open(os.path.join(folder, "command.txt"), encoding="utf-8") as f:
            self.command = f.read().strip()
        self.status = {}
        with open(os.path.join(folder, "status.txt"), encoding="utf-8") as f:
            for line in f:
                if "=" in line:
                    key, value = line.rstrip("\n").split("=", 1)
                    self.status[key] = value
        if self.status.get("rc") != "0":
            fail("%s ended with status %s; its stderr is in %s" %
                 (self.command, self.status.get("rc"), os.path.join(folder, "stderr.log")))
        self._stdout = None

    def stdout(self):
        if self._stdout is None:
            self._stdout = read_json(os.path.join(self.folder, "stdout.json"))
        return self._stdout

    def out_json(self, name):
        return read_json(os.path.join(self.folder, "out", name))

    def metrics(self):
        """A fit's metrics: the metrics.json it wrote (the stdout JSON where there is none)."""
        path = os.path.join(self.folder, "out", "metrics.json")
        return read_json(path) if os.path.exists(path) else self.stdout()

    def wall(self):
        return float(self.status["wall_s"])


def table_runs(work, table):
    """The table's runs in the order they ran, as {(row, role): Run} and the rows' order."""
    order = os.path.join(work, table, "order")
    if not os.path.exists(order):
        fail("%s is missing: run scripts/make_results.sh, which writes it" % order)
    runs, rows = {}, []
    with open(order, encoding="utf-8") as f:
        for name in (line.strip() for line in f):
            if not name:
                continue
            run = Run(os.path.join(work, table, name))
            runs[(run.row, run.role)] = run
            if run.row not in rows:
                rows.append(run.row)
    return runs, rows


def num(value, digits=2):
    if value is None:
        return "n/a"
    return "%.*f" % (digits, value)


def md_table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def commands_block(runs):
    return "```sh\n" + "\n".join(r.command for r in runs) + "\n```"


def footer(runs):
    """The machine and the commit the runs ran on, and the machine's load as each started."""
    def values(key):
        return sorted({r.status.get(key, "unknown") for r in runs})
    loads = [float(r.status["load1"]) for r in runs if "load1" in r.status]
    tree = {"clean": "tracked files clean", "dirty": "with uncommitted changes to tracked files"}
    commits = ", ".join("%s (%s)" % (c, tree.get(t, "tree state unknown"))
                        for c, t in sorted({(r.status.get("commit", "unknown"), r.status.get("tree", "unknown"))
                                            for r in runs}))
    load = ""
    if loads:
        load = "; load average (1 min) as the commands started: %.2f" % min(loads)
        if max(loads) != min(loads):
            load += " to %.2f" % max(loads)
    return ("Machine: %s, %s cores; den --threads %s. Commit: %s%s." %
            (" / ".join(values("cpu")), "/".join(values("cores")), "/".join(values("threads")), commits, load))


def section(text, table, runs):
    """A table preceded by the commands of its rows and followed by the machine and commit."""
    if not runs:
        return "%s\n\nNot run by this invocation of the script (its `--only` left this table out).\n" % text
    return "%s\n\n%s\n\n%s\n\n%s\n" % (text, commands_block(runs), table, footer(runs))


def header(title, quick, what):
    lines = ["# " + title, "",
             "Generated by `bash %s` (every figure below, from the commands given above its table): do not edit "
             "by hand; run the script again instead. %s" % (SCRIPT, what)]
    if quick:
        lines += ["", "**A `--quick` check run** (`bash %s --quick`): budgets, objects, views and benches are "
                  "shrunk so that the script runs in minutes. Its figures check the script, they are not results."
                  % SCRIPT]
    return "\n".join(lines) + "\n"


def object_name(label):
    return OBJECTS[label][0] if label in OBJECTS else label


# results.md -------------------------------------------------------------------------------------------------------

def diligent_section(work):
    runs, rows = table_runs(work, "diligent")
    body = []
    for label in rows:
        run = runs[(label, "fit")]
        m = run.metrics()
        paper = OBJECTS.get(label, (None, None, None))[1]
        train = m.get("psnr_db")
        gap = num(train - paper) if train is not None and paper is not None else "n/a"
        body.append([object_name(label), m.get("n_points"), "%s / %s" % (m.get("n_train_images"),
                     m.get("n_test_images")), m.get("epochs"), m.get("stop_reason", "n/a"), num(m.get("seconds"), 1),
                     num(run.wall(), 1), num(train), num(m.get("psnr_test_db")), num(paper, 1), gap])
    table = md_table(["object", "n_p", "training / held-out images", "epochs", "stopped by", "fit s",
                      "command wall s", "train PSNR (dB)", "held-out PSNR (dB)", "paper DEN (dB)",
                      "train - paper DEN (dB)"], body)
    text = ("## DiLiGenT: DEN at den fit's defaults\n\n"
            "`den fit` at its defaults (options only for the data and the outputs, and `--seconds` in a quick run), "
            "one object at a time. "
            "\"fit s\" is metrics.json's `seconds` (the whole fit, k-means start and final encoding included); "
            "\"command wall s\" also counts loading and writing the outputs. The paper's DEN figure is its "
            "Table 3, a training PSNR.")
    return section(text, table, [runs[(r, "fit")] for r in rows])


def baselines_section(work):
    runs, rows = table_runs(work, "baselines")
    body = []
    for label in rows:
        cells = [object_name(label)]
        for method in BASELINES:
            run = runs.get((label, method))
            if run is None:
                cells.append("not run")
                continue
            m = run.metrics()
            cells.append("%s / %s (%s, %s s)" % (num(m.get("psnr_db")), num(m.get("psnr_test_db")),
                                                 m.get("epochs"), num(m.get("seconds"), 1)))
        cells.append(num(OBJECTS.get(label, (None, None, None))[2], 1))
        body.append(cells)
    table = md_table(["object", "IO", "DSC", "ACLS", "paper ACLS (dB)"], body)
    text = ("## DiLiGenT: the baselines at the same budget\n\n"
            "`den fit --method io|dsc|acls` on the same objects with den fit's other defaults (the same budget, "
            "masks, held-out images and metric as DEN above). Each cell: training / held-out PSNR in dB "
            "(iterations, seconds of the whole fit). The paper's ACLS figure is its Table 3 (DiLiGenT's "
            "distributed fits of Alldrin et al.), not den's ACLS.")
    order = [runs[(r, m)] for r in rows for m in BASELINES if (r, m) in runs]
    return section(text, table, order)


def ndf_errors(m):
    per = (m.get("ground_truth_materials") or {}).get("materials") or []
    return ", ".join("%s %s" % (p.get("name"), num(p.get("ndf_rel_err"))) for p in per) or "n/a"


def roundtrip_section(work):
    runs, rows = table_runs(work, "roundtrip")
    body = []
    for row in rows:
        mesh, lights = row.split("-", 1)
        m = runs[(row, "fit")].metrics()
        synth = runs[(row, "synth")].stdout()
        capture = m.get("capture") or {}
        truth = m.get("ground_truth_render") or {}
        body.append([mesh, lights, "%s / %s" % (m.get("n_train_images"), m.get("n_test_images")),
                     num((synth.get("seconds") or {}).get("total"), 1),
                     "%s (%s)" % (capture.get("kept_texels", "n/a"), capture.get("covered_texels", "n/a")),
                     m.get("epochs"), num(m.get("seconds"), 1),
                     "%s / %s" % (num(m.get("psnr_db")), num(m.get("psnr_test_db"))),
                     "%s / %s" % (num(truth.get("psnr_db")), num(truth.get("psnr_test_db"))),
                     num(m.get("material_accuracy"), 3), num(m.get("ndf_rel_err")), ndf_errors(m)])
    table = md_table(["capture", "lights", "training / held-out views", "den synth s", "texels kept (covered)",
                      "epochs", "fit s",
                      "train / held-out PSNR (dB)", "true materials (dB)", "material_accuracy",
                      "ndf_rel_err (worst)", "ndf_rel_err per material"], body)
    text = ("## 3D round trips: den synth, then den fit at its defaults\n\n"
            "`den synth` renders a capture of a shared glTF mesh with three known materials (RGL's measured "
            "paper_white and two presets, seed 0), then `den fit` fits its scene.json at its defaults (n_c = the "
            "number of materials). \"true materials\" is metrics.json's `ground_truth_render`: the PSNR the true "
            "materials themselves reach on the same gathered observations (training / held out), the ceiling "
            "gathering and the sensor leave a fit. `material_accuracy` and `ndf_rel_err` are as metrics.json "
            "defines them (the worst material's NDF error, then each material's).")
    order = [runs[(r, role)] for r in rows for role in ("synth", "fit")]
    return section(text, table, order)


# performance.md ---------------------------------------------------------------------------------------------------

def epoch_sections(work):
    runs, rows = table_runs(work, "epoch")
    out = []
    for row in rows:
        run = runs[(row, "bench")]
        j = run.stdout()
        parts = dict(j.get("parts") or {})
        body = [[label, num(parts.pop(key + "_s"), 3)] for key, label in EPOCH_PARTS if key + "_s" in parts]
        body += [[name[:-2] if name.endswith("_s") else name, num(value, 3)] for name, value in parts.items()]
        body.append(["sum of the parts", num(j.get("parts_sum_s"), 3)])
        body.append(["**epoch** (median of the timed epochs, the first a warm-up)", "**%s**" % num(j.get("epoch_s"), 3)])
        text = ("## A DEN epoch: `den bench epoch` on %s\n\n"
                "den fit's training, step by step with a clock around each part (%s points, %s training images, "
                "n_c %s, batches of %s); seconds per epoch." %
                (object_name(row), j.get("n_points"), j.get("n_images"), j.get("n_c"), j.get("batch_size")))
        out.append(section(text, md_table(["part of an epoch", "seconds"], body), [run]))
        machine, bound = j.get("machine") or {}, j.get("bound") or {}
        body = [["memory bandwidth (triad)", num(machine.get("memory_bandwidth_gb_s")) + " GB/s",
                 "%s MB of training observations, read once" % num((bound.get("observation_bytes") or 0) / 1e6, 0),
                 num(bound.get("bytes_s"), 4)],
                ["FMA rate (AVX2: %s)" % machine.get("fma_avx2"), num(machine.get("fma_gmacs"), 1) + " G/s",
                 "%s G multiply-adds in the kernels" % num((bound.get("kernel_fma_ops") or 0) / 1e9),
                 num(bound.get("kernel_fma_s"), 4)],
                ["division rate", num(machine.get("division_g_s")) + " G/s",
                 "%s G divisions in the kernels" % num((bound.get("kernel_divisions") or 0) / 1e9),
                 num(bound.get("kernel_division_s"), 4)],
                ["GEMM rate at the encoder's shapes (one call; two halves side by side)",
                 "%s; %s G multiply-adds/s" % (num(machine.get("encoder_gemm_gmacs"), 1),
                                               num(machine.get("encoder_gemm_two_halves_gmacs"), 1)),
                 "%s G multiply-adds in the encoder (forward and backward)" %
                 num((bound.get("encoder_macs") or 0) / 1e9), num(bound.get("encoder_gemm_s"), 4)],
                ["**the bound**: max(bytes, kernels + GEMMs)", "", "", "**%s**" % num(bound.get("bound_s"), 4)],
                ["**epoch / bound**", "", "", "**%s**" % num(j.get("epoch_over_bound"))]]
        text = ("The same run's measurements of the machine, and the epoch's bound from them (the bench's "
                "`machine` and `bound`; its loops ran in parallel: %s)." % j.get("machine_loops_parallel"))
        out.append(section(text, md_table(["machine, %s threads" % j.get("threads"), "measured", "an epoch's share",
                                           "its bound (s)"], body), [run]))
    return "\n".join(out)


def frontier_sections(work):
    runs, rows = table_runs(work, "frontier")
    out = []
    for row in rows:
        run = runs[(row, "bench")]
        j = run.out_json("frontier.json")
        best = {}
        for r in j.get("runs", []):
            t = r.get("psnr_test_db")
            if t is not None and t > best.get(r["budget_s"], -1e300):
                best[r["budget_s"]] = t
        body = []
        for r in j.get("runs", []):
            t = r.get("psnr_test_db")
            held = num(t)
            if t is not None and t == best.get(r["budget_s"]):
                held = "**%s**" % held
            body.append([num(r.get("budget_s"), 0), r.get("method"), num(r.get("psnr_db")), held,
                         num(r.get("seconds"), 2), "%+.1f %%" % (100 * r.get("over_budget", 0)), r.get("iterations"),
                         r.get("stop_reason")])
        text = ("## The frontier: `den bench frontier` on %s\n\n"
                "den's default (`den fit` with no option but the budget) and each baseline (uncapped) on one "
                "prepared capture, per budget; \"seconds\" is the fit's wall time, k-means start included. Bold: "
                "the best held-out PSNR at that budget." % object_name(row))
        out.append(section(text, md_table(["budget (s)", "method", "train PSNR (dB)", "held-out PSNR (dB)",
                                           "seconds", "over the budget", "iterations", "stopped by"], body), [run]))
    return "\n".join(out)


def gather_section(work):
    runs, rows = table_runs(work, "gather")
    body = []
    for row in rows:
        j = runs[(row, "bench")].stdout()
        mesh, lights = row.split("-", 1)
        for r in j.get("runs", []):
            shadows = r.get("shadow_rays")
            body.append([mesh, lights, j.get("views"), "%s^2" % j.get("texture_size"), r.get("threads"),
                         num(r.get("seconds")), num(r.get("seconds_images")), num(r.get("seconds_camera_rays")),
                         num((r.get("camera_rays_per_s") or 0) / 1e6),
                         num(r.get("seconds_shadow_rays")) if shadows else "none",
                         num((r.get("shadow_rays_per_s") or 0) / 1e6) if shadows else "none",
                         num(r.get("peak_tensor_mb"), 0), num(j.get("peak_rss_mb"), 0)])
    table = md_table(["capture", "lights", "views", "atlas", "threads", "seconds", "reading images s",
                      "camera rays s", "camera rays (M/s)", "shadow rays s", "shadow rays (M/s)",
                      "peak tensor storage (MB)", "peak RSS of the bench (MB)"], body)
    text = ("## Gathering: `den bench gather` on the Suzanne captures\n\n"
            "Gathering the round trips' Suzanne captures ([results.md](results.md)) into texture space, on 1 thread "
            "and on all, after a warm-up. The ray rates include the tensor work around each query. A co-located "
            "capture needs no shadow rays.")
    return section(text, table, [runs[(r, "bench")] for r in rows])


def relight_section(work):
    runs, rows = table_runs(work, "relight")
    body = []
    for row in rows:
        j = runs[(row, "bench")].stdout()
        mesh, lights = row.split("-", 1)
        for r in j.get("runs", []):
            lighting = r.get("lighting")
            if lighting == "envmap":
                lighting = "environment map, %s spp" % j.get("spp")
            body.append([mesh, lights, lighting, "%s^2" % j.get("size"), num(r.get("seconds")),
                         r.get("camera_rays"), r.get("shadow_rays"), num((r.get("rays_per_s") or 0) / 1e6),
                         num(j.get("load_seconds"), 1)])
    table = md_table(["fit", "lights", "lighting", "image", "seconds", "camera rays", "shadow rays",
                      "rays per second (M)", "loading the model and capture (s)"], body)
    text = ("## Relighting: `den bench relight` on the Suzanne fits\n\n"
            "The round trips' Suzanne fits relit from capture view %s's camera, under the shared Venice sunset "
            "map and under the view's own light, with %s primary rays per pixel."
            % (", ".join(sorted({str(runs[(r, 'bench')].stdout().get("view")) for r in rows})),
               ", ".join(sorted({str(runs[(r, 'bench')].stdout().get("samples_per_pixel")) for r in rows}))))
    return section(text, table, [runs[(r, "bench")] for r in rows])


def write_page(path, text):
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)
    print("results_tables: wrote " + path)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", required=True, help="make_results.sh's folder of runs")
    parser.add_argument("--out", required=True, help="where results.md and performance.md go")
    parser.add_argument("--quick", action="store_true", help="the runs are a --quick check")
    a = parser.parse_args()
    os.makedirs(a.out, exist_ok=True)
    results = [header("Results", a.quick, "What den's fits reach: DiLiGenT against the paper, the baselines, and "
                      "round trips through synthetic captures with ground truth. Timings are in [performance.md](performance.md)."),
               diligent_section(a.work), baselines_section(a.work), roundtrip_section(a.work)]
    performance = [header("Performance", a.quick, "Where den's time goes and how fast its parts run, on the "
                          "machine named under each table: timings move with the machine and whatever else runs "
                          "on it."),
                   epoch_sections(a.work), frontier_sections(a.work), gather_section(a.work), relight_section(a.work)]
    write_page(os.path.join(a.out, "results.md"), "\n".join(results))
    write_page(os.path.join(a.out, "performance.md"), "\n".join(performance))


if __name__ == "__main__":
    main()
