//! candle-frnn: b4c's F-RNN-EL in candle (autodiff, CPU), timed the way
//! `b4c bench train` / `b4c bench infer` time the hand-written kernels.
//!
//! Usage (prints JSON):
//! - `candle-frnn` (or `candle-frnn all`): re-runs itself for each timing
//!   with the thread settings of that timing (candle reads
//!   `RAYON_NUM_THREADS` / `CANDLE_NUM_THREADS` once per process) and prints
//!   one combined JSON object.
//! - `candle-frnn train [--chunks C] [--epochs E] [--warmup W] [--pad real|none]`:
//!   one JSON line, milliseconds per full-batch epoch (forward + backward +
//!   Adam) on 1888 sequences x 7 steps of the `all` setting's shape (random
//!   values, padding like the real fold unless `--pad none`). `--chunks 2`
//!   splits the batch in two halves whose gradients two OS threads compute
//!   (as b4c's trainer does); `--chunks 1` is one graph, parallel inside
//!   candle's ops when `RAYON_NUM_THREADS` > 1.
//! - `candle-frnn infer [--model FILE] [--updates N]`: microseconds per
//!   incremental update of one stream (batch 1).
//! - `candle-frnn parity`: only with `--features parity` (builds b4c's
//!   anticipator crate): candle's outputs, loss and gradient against b4c's.

mod model;
#[cfg(feature = "parity")]
mod parity;

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use serde_json::{json, Value};

use model::{loss, random_data, Batch, Params, Shape, Stream};

/// The `all` fold-1 training set of `b4c bench train`.
const SEQUENCES: usize = 1888;
const STEPS: usize = 7;
/// b4c's TrainConfig defaults for F-RNN-EL.
const LEARNING_RATE: f64 = 5e-3;
const CLIP_NORM: f64 = 5.0;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

fn percentile(mut v: Vec<f64>, q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let i = ((v.len() as f64 - 1.0) * q).round() as usize;
    v.get(i).copied().unwrap_or(0.0)
}

fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg").ok()?.split_whitespace().next()?.parse().ok()
}

/// CPU time (user + system) of this process so far, milliseconds (Linux).
fn cpu_ms() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks * 10.0)
}

fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// `--name value` from the arguments.
fn opt<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> Result<T> {
    match args.iter().position(|a| a == name) {
        Some(k) => {
            let v = args.get(k + 1).with_context(|| format!("{name} needs a value"))?;
            v.parse().map_err(|_| anyhow::anyhow!("bad value {v:?} for {name}"))
        }
        None => Ok(default),
    }
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cmd = args.first().map(String::as_str).unwrap_or("all");
    let rest = args.get(1..).unwrap_or_default();
    let out = match cmd {
        "all" => run_all(rest)?,
        "train" => bench_train(rest)?,
        "infer" => bench_infer(rest)?,
        "parity" => run_parity(rest)?,
        other => bail!("unknown command {other:?}: expected all, train, infer or parity"),
    };
    println!("{out}");
    Ok(())
}

#[cfg(feature = "parity")]
fn run_parity(args: &[String]) -> Result<Value> {
    parity::run(args)
}

#[cfg(not(feature = "parity"))]
fn run_parity(_args: &[String]) -> Result<Value> {
    bail!("built without the parity feature: cargo run --release --features parity -- parity")
}

/// One full-batch epoch: the chunks' gradients (one OS thread per chunk
/// when there are several), summed, clipped to `CLIP_NORM` (global norm, as
/// b4c), then an Adam step. Returns the loss.
fn epoch(p: &Params, opt: &mut AdamW, chunks: &[Batch]) -> Result<f64> {
    let grad_of = |c: &Batch| -> candle_core::Result<(f64, candle_core::backprop::GradStore)> {
        let l = loss(p, c)?;
        let g = l.backward()?;
        Ok((f64::from(l.to_scalar::<f32>()?), g))
    };
    let mut results = if chunks.len() == 1 {
        vec![grad_of(&chunks[0])?]
    } else {
        std::thread::scope(|s| {
            let handles: Vec<_> = chunks[1..].iter().map(|c| s.spawn(|| grad_of(c))).collect();
            let mut out = vec![grad_of(&chunks[0])];
            out.extend(handles.into_iter().map(|h| h.join().expect("gradient thread panicked")));
            out.into_iter().collect::<candle_core::Result<Vec<_>>>()
        })?
    };
    let loss_sum: f64 = results.iter().map(|(l, _)| l).sum();
    let (_, mut grads) = results.remove(0);
    let vars = p.vars();
    let mut summed = Vec::with_capacity(vars.len());
    for v in &vars {
        let mut g = grads.get(v).context("no gradient for a parameter")?.clone();
        for (_, other) in &results {
            g = (g + other.get(v).context("no gradient for a parameter")?)?;
        }
        summed.push(g);
    }
    let sq: Vec<Tensor> = summed.iter().map(|g| g.sqr()?.sum_all()).collect::<candle_core::Result<_>>()?;
    let norm = f64::from(Tensor::stack(&sq, 0)?.sum_all()?.to_scalar::<f32>()?).sqrt();
    let scale = if norm > CLIP_NORM { CLIP_NORM / norm } else { 1.0 };
    for (v, g) in vars.iter().zip(summed) {
        let g = if scale != 1.0 { (g * scale)? } else { g };
        grads.insert(v, g);
    }
    opt.step(&grads)?;
    Ok(loss_sum)
}

fn bench_train(args: &[String]) -> Result<Value> {
    let chunks_n: usize = opt(args, "--chunks", 1)?;
    let epochs: usize = opt(args, "--epochs", 30)?;
    let warmup: usize = opt(args, "--warmup", 3)?;
    if epochs == 0 || chunks_n == 0 {
        bail!("--epochs and --chunks must be positive");
    }
    let dev = Device::Cpu;
    let shape = Shape::ALL;
    let pad = opt::<String>(args, "--pad", "real".into())? != "none";
    let (xs, mask, labels) = random_data(&shape, STEPS, SEQUENCES, 7, pad);
    let real_steps = mask.iter().filter(|&&m| m != 0.0).count();
    let d = shape.input_dims();
    // Contiguous row ranges per chunk, as b4c's make_chunks.
    let chunks = (0..chunks_n)
        .map(|c| {
            let (lo, hi) = (c * SEQUENCES / chunks_n, (c + 1) * SEQUENCES / chunks_n);
            let b = hi - lo;
            let mut cx = Vec::with_capacity(STEPS * b * d);
            let mut cm = Vec::with_capacity(STEPS * b);
            for step in 0..STEPS {
                cx.extend_from_slice(&xs[(step * SEQUENCES + lo) * d..(step * SEQUENCES + hi) * d]);
                cm.extend_from_slice(&mask[step * SEQUENCES + lo..step * SEQUENCES + hi]);
            }
            Ok(Batch::pack(&shape, &cx, &cm, &labels[lo..hi], STEPS, SEQUENCES, true, &dev)?)
        })
        .collect::<Result<Vec<_>>>()?;
    let p = Params::init(shape, 1, &dev)?;
    let cfg = ParamsAdamW { lr: LEARNING_RATE, beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.0 };
    let mut adam = AdamW::new(p.vars(), cfg)?;
    let mut first_loss = f64::NAN;
    let mut last_loss = f64::NAN;
    for k in 0..warmup {
        let l = epoch(&p, &mut adam, &chunks)?;
        if k == 0 {
            first_loss = l;
        }
    }
    let cpu0 = cpu_ms();
    let mut times = Vec::with_capacity(epochs);
    for _ in 0..epochs {
        let t = Instant::now();
        last_loss = epoch(&p, &mut adam, &chunks)?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let cpu_per_epoch = cpu0.zip(cpu_ms()).map(|(a, b)| (b - a) / epochs as f64);
    if !last_loss.is_finite() {
        bail!("the loss became non-finite");
    }
    Ok(json!({
        "bench": "train",
        "impl": "candle",
        "sequences": SEQUENCES,
        "steps": STEPS,
        "input_dims": d,
        "real_steps": real_steps,
        "padding": if pad { "like all fold 1 (left-padded sequences of 5 and 6 steps)" } else { "none" },
        "chunks": chunks_n,
        "chunk_sequences": chunks.iter().map(|c| c.b).collect::<Vec<_>>(),
        "rayon_num_threads": std::env::var("RAYON_NUM_THREADS").ok(),
        "candle_threads": candle_core::utils::get_num_threads(),
        "warmup_epochs": warmup,
        "epochs": epochs,
        "epoch_ms_median": median(times.clone()),
        "epoch_ms_min": times.iter().copied().fold(f64::INFINITY, f64::min),
        "epoch_ms_p90": percentile(times, 0.9),
        "cpu_ms_per_epoch": cpu_per_epoch,
        "loss_first": first_loss,
        "loss_last": last_loss,
        "params": p.count(),
        "peak_rss_mib": peak_rss_mib(),
        "load_average_1m": load_average(),
    }))
}

fn bench_infer(args: &[String]) -> Result<Value> {
    let updates: usize = opt(args, "--updates", 20000)?;
    let dev = Device::Cpu;
    let model: Option<PathBuf> = args.iter().position(|a| a == "--model").and_then(|k| args.get(k + 1)).map(PathBuf::from);
    let (p, source) = match &model {
        Some(path) => (Params::load_b4c(path, &dev)?, path.display().to_string()),
        None => (Params::init(Shape::ALL, 1, &dev)?, "random init, all setting (13 dims)".to_string()),
    };
    let net = p.frozen();
    let d = net.shape.input_dims();
    // The inputs of `b4c bench infer`; the cost does not depend on them.
    let inputs: Vec<Vec<f32>> =
        (0..64).map(|i| (0..d).map(|k| (((i * 31 + k * 7) % 17) as f32) / 17.0).collect()).collect();
    let mut stream = Stream::default();
    let mut times = Vec::with_capacity(updates);
    let mut sink = 0.0f32;
    // Warm-up, untimed.
    for x in &inputs {
        sink += net.step(&mut stream, x, &dev)?[1];
    }
    for i in 0..updates.max(1) {
        // Restart every 64 updates, as `b4c bench infer` does.
        if i % 64 == 0 {
            stream.reset();
        }
        let t = Instant::now();
        let probs = net.step(&mut stream, &inputs[i % inputs.len()], &dev)?;
        sink += probs[1];
        times.push(t.elapsed().as_secs_f64() * 1e6);
    }
    let mean = times.iter().sum::<f64>() / times.len() as f64;
    Ok(json!({
        "bench": "infer",
        "impl": "candle",
        "model": source,
        "input_dims": d,
        "updates": times.len(),
        "update_us_median": median(times.clone()),
        "update_us_p90": percentile(times.clone(), 0.9),
        "update_us_mean": mean,
        "candle_threads": candle_core::utils::get_num_threads(),
        "load_average_1m": load_average(),
        "checksum": sink,
    }))
}

/// Runs this binary again with `env` set and parses its JSON line.
fn child(sub: &[&str], env: &[(&str, &str)]) -> Result<Value> {
    let exe = std::env::current_exe()?;
    let mut cmd = Command::new(exe);
    cmd.args(sub);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let out = cmd.output()?;
    if !out.status.success() {
        bail!("{sub:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    }
    let text = String::from_utf8(out.stdout)?;
    let line = text.lines().last().context("no output")?;
    Ok(serde_json::from_str(line)?)
}

fn run_all(args: &[String]) -> Result<Value> {
    let epochs: String = opt(args, "--epochs", 30usize)?.to_string();
    let updates: String = opt(args, "--updates", 20000usize)?.to_string();
    let model: Option<String> = args.iter().position(|a| a == "--model").and_then(|k| args.get(k + 1)).cloned();
    let one = [("RAYON_NUM_THREADS", "1"), ("CANDLE_NUM_THREADS", "1")];
    let two = [("RAYON_NUM_THREADS", "2"), ("CANDLE_NUM_THREADS", "2")];
    let load_start = load_average();
    let t1 = child(&["train", "--chunks", "1", "--epochs", &epochs], &one)?;
    let t2_ops = child(&["train", "--chunks", "1", "--epochs", &epochs], &two)?;
    let t2_chunks = child(&["train", "--chunks", "2", "--epochs", &epochs], &one)?;
    let mut infer_args = vec!["infer", "--updates", &updates];
    if let Some(m) = &model {
        infer_args.extend(["--model", m.as_str()]);
    }
    let infer = child(&infer_args, &one)?;
    #[cfg(feature = "parity")]
    let parity = child(&["parity"], &one)?;
    #[cfg(not(feature = "parity"))]
    let parity = json!("not checked in this build (PARITY=1 run.sh, or cargo build --features parity)");
    let ms = |v: &Value| v["epoch_ms_median"].as_f64().unwrap_or(f64::NAN);
    // Two threads: the better of candle's own op-level threading and two
    // gradient chunks on two OS threads (b4c's scheme).
    let (best2, how2) = if ms(&t2_ops) <= ms(&t2_chunks) {
        (ms(&t2_ops), "one graph, RAYON_NUM_THREADS=2 (candle op-level threads)")
    } else {
        (ms(&t2_chunks), "two gradient chunks on two OS threads, candle single-threaded ops")
    };
    Ok(json!({
        "impl": "candle",
        "candle_version": env!("CANDLE_CORE_VERSION"),
        "device": "cpu (no mkl, no accelerate)",
        "model": "f-rnn-el (LSTM 64 on 9 face dims, fusion 64 on [h; 4 outside], softmax 6), exponential loss, Adam lr 5e-3, clip 5, full batch",
        "sequences": SEQUENCES,
        "steps": STEPS,
        "params": t1["params"],
        "train_epoch_ms_median": {
            "threads_1": ms(&t1),
            "threads_2": best2,
            "threads_2_how": how2,
            "threads_2_op_parallel": ms(&t2_ops),
            "threads_2_two_chunks": ms(&t2_chunks),
        },
        "infer_step_us_median": infer["update_us_median"],
        "infer_model": infer["model"],
        "load_average_1m": {"start": load_start, "end": load_average()},
        "parity": parity,
        "runs": {"train_threads_1": t1, "train_threads_2_ops": t2_ops, "train_threads_2_chunks": t2_chunks, "infer": infer},
    }))
}
