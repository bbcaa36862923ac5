//! Road networks generated from a scenario's parameters with SUMO's own
//! `netconvert` (from plain node/edge XML written here), cached by a hash
//! of everything that goes into them so repeated runs do not regenerate.
//!
//! Layouts (coordinates in metres, x east, y north, driving on the right):
//! - `freeway`: one eastbound carriageway `fw0..fwN` along y = 0, with
//!   one-lane off-ramps `off1..` to the south ending in sinks;
//! - `grid`: n x n two-way streets named like netgenerate's (`A0B0`),
//!   junctions signalised or priority;
//! - `mixed`: the freeway with an off-ramp `off1` into the grid south of
//!   it, an on-ramp `on1` back, and a second off-ramp `off2` into the grid
//!   again (a loop ramp: it leaves past the grid), so a drive alternates
//!   freeway and city.

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use super::error::RoadError;
use crate::scenario::{NetworkKind, NetworkSpec};
use crate::sumo::{SumoTools, LIBSUMO_VERSION};

/// Bump when the generated layout changes, so caches are not reused.
const GENERATOR_VERSION: u32 = 5;

/// Average lateral acceleration (m/s^2) netconvert allows through a
/// junction's turns (its default is 5.5). The real Brain4Cars turns are
/// slow: the speed feature of the window at a turn's start has a median of
/// 14 km/h over the known-speed turn events (10th-90th percentile 1-69),
/// against 25-40 km/h for turns through netconvert's default limit; 2.5
/// gives about 17 km/h through the grid's 9 m corners.
const TURN_LATERAL_ACCEL_MS2: f64 = 2.5;
/// Signal cycle (s): urban fixed-time plans run 60-90 s; the shorter end
/// keeps a red light's wait within a scripted drive's slots.
pub const TLS_CYCLE_S: u32 = 60;

/// Geographic origin of generated networks (network point 0, 0): they have
/// no projection of their own (the eclipse-sumo wheel ships no proj.db), so
/// latitude and longitude come from a local tangent plane at this point.
pub const GEO_ORIGIN_DEG: (f64, f64) = (48.137, 11.575);

/// Latitude and longitude (degrees) of a generated network's point, on the
/// tangent plane at [`GEO_ORIGIN_DEG`] (error under a metre over 10 km).
pub fn local_lat_lon(xy: [f64; 2]) -> (f64, f64) {
    const EARTH_RADIUS_M: f64 = 6_378_137.0;
    let (lat0, lon0) = GEO_ORIGIN_DEG;
    let lat = lat0 + (xy[1] / EARTH_RADIUS_M).to_degrees();
    let lon = lon0 + (xy[0] / (EARTH_RADIUS_M * lat0.to_radians().cos())).to_degrees();
    (lat, lon)
}

struct Node {
    id: String,
    x: f64,
    y: f64,
    tls: bool,
}

struct Edge {
    id: String,
    from: String,
    to: String,
    lanes: u32,
    speed_ms: f64,
    priority: i32,
    /// Points between the end nodes; empty: a straight edge.
    shape: Vec<[f64; 2]>,
}

#[derive(Default)]
struct Plain {
    nodes: Vec<Node>,
    edges: Vec<Edge>,
}

impl Plain {
    fn node(&mut self, id: impl Into<String>, x: f64, y: f64, tls: bool) {
        self.nodes.push(Node { id: id.into(), x, y, tls });
    }
    fn edge(&mut self, id: impl Into<String>, from: &str, to: &str, lanes: u32, speed_kmh: f64, priority: i32) {
        self.edges.push(Edge {
            id: id.into(),
            from: from.into(),
            to: to.into(),
            lanes,
            speed_ms: speed_kmh / 3.6,
            priority,
            shape: Vec::new(),
        });
    }
    /// An edge through `via` (netconvert's `shape`, end nodes added).
    #[allow(clippy::too_many_arguments)]
    fn curved_edge(&mut self, id: &str, from: &str, to: &str, lanes: u32, speed_kmh: f64, priority: i32, via: Vec<[f64; 2]>) {
        self.edge(id, from, to, lanes, speed_kmh, priority);
        if let Some(e) = self.edges.last_mut() {
            e.shape = via;
        }
    }
    fn node_xy(&self, id: &str) -> Option<[f64; 2]> {
        self.nodes.iter().find(|n| n.id == id).map(|n| [n.x, n.y])
    }

    /// The signalised nodes to shift by a quarter and by a half of the
    /// cycle (both: three quarters), by a hash of their id. With every
    /// signal in phase a scripted drive, whose turns and blocks keep a
    /// rhythm, met green at nearly every junction; real drives stop at a
    /// red light about every other one.
    fn tls_offsets(&self) -> (Vec<String>, Vec<String>) {
        let mut quarter = Vec::new();
        let mut half = Vec::new();
        for n in self.nodes.iter().filter(|n| n.tls) {
            let h = n.id.bytes().fold(0x5EED_u64, |h, b| h.wrapping_mul(31).wrapping_add(u64::from(b)));
            let k = anticipator::rng::SplitMix64::new(h).next_u64() % 4;
            if k & 1 == 1 {
                quarter.push(n.id.clone());
            }
            if k & 2 == 2 {
                half.push(n.id.clone());
            }
        }
        (quarter, half)
    }

    fn nodes_xml(&self) -> String {
        let mut s = String::from("<nodes>\n");
        for n in &self.nodes {
            let kind = if n.tls { "traffic_light" } else { "priority" };
            let _ = writeln!(s, "  <node id=\"{}\" x=\"{:.2}\" y=\"{:.2}\" type=\"{kind}\"/>", n.id, n.x, n.y);
        }
        s.push_str("</nodes>\n");
        s
    }

    fn edges_xml(&self) -> String {
        let mut s = String::from("<edges>\n");
        for e in &self.edges {
            let _ = write!(
                s,
                "  <edge id=\"{}\" from=\"{}\" to=\"{}\" numLanes=\"{}\" speed=\"{:.3}\" priority=\"{}\"",
                e.id, e.from, e.to, e.lanes, e.speed_ms, e.priority
            );
            if !e.shape.is_empty() {
                let ends = [&e.from, &e.to].map(|n| self.node_xy(n).unwrap_or([0.0, 0.0]));
                let pts: Vec<String> =
                    std::iter::once(ends[0]).chain(e.shape.iter().copied()).chain(std::iter::once(ends[1])).map(|p| format!("{:.2},{:.2}", p[0], p[1])).collect();
                let _ = write!(s, " shape=\"{}\"", pts.join(" "));
            }
            s.push_str("/>\n");
        }
        s.push_str("</edges>\n");
        s
    }
}

fn freeway(p: &mut Plain, spec: &NetworkSpec, ramp_points: &[f64]) -> Vec<String> {
    let mut xs: Vec<f64> = (0..)
        .map(|i| f64::from(i) * 500.0)
        .take_while(|x| *x < spec.freeway_length_m - 100.0)
        .collect();
    xs.push(spec.freeway_length_m);
    for &r in ramp_points {
        if !xs.iter().any(|x| (x - r).abs() < 1.0) {
            xs.push(r);
        }
    }
    xs.sort_by(f64::total_cmp);
    let mut ids = Vec::new();
    for (i, x) in xs.iter().enumerate() {
        let id = format!("fw{i}");
        p.node(&id, *x, 0.0, false);
        ids.push(id);
    }
    for i in 0..xs.len() - 1 {
        p.edge(format!("fw{i}"), &ids[i], &ids[i + 1], spec.freeway_lanes, spec.freeway_speed_kmh, 10);
    }
    // Node ids at each ramp point, in ramp order.
    ramp_points
        .iter()
        .map(|r| {
            let i = xs.iter().position(|x| (x - r).abs() < 1.0).unwrap_or(0);
            ids[i].clone()
        })
        .collect()
}

/// The second off-ramp leaves the freeway past the grid, so it loops
/// back: off to the right at a shallow angle, a half circle to the right,
/// then west at `to_y` (the grid node's y) into the grid's east side. A
/// straight edge from the freeway node to the grid left the carriageway
/// at 167 degrees, a hairpin no car takes: the ego, at full lock and
/// 2 m/s, ran 3 m wide of it into a ramp vehicle.
fn loop_back(from_x: f64, to_y: f64) -> Vec<[f64; 2]> {
    let start = [from_x + 60.0, -12.0];
    let radius = (start[1] - to_y) / 2.0;
    let centre = [start[0], start[1] - radius];
    (0..=12)
        .map(|k| {
            let a = std::f64::consts::PI * f64::from(k) / 12.0;
            [centre[0] + radius * a.sin(), centre[1] + radius * a.cos()]
        })
        .collect()
}

fn grid_name(i: u32, j: u32) -> String {
    format!("{}{j}", char::from(b'A' + i as u8))
}

fn grid(p: &mut Plain, spec: &NetworkSpec, x0: f64, y0: f64, down: bool) {
    let n = spec.grid_size;
    let b = spec.grid_block_m;
    for i in 0..n {
        for j in 0..n {
            let y = if down { y0 - f64::from(j) * b } else { y0 + f64::from(j) * b };
            p.node(grid_name(i, j), x0 + f64::from(i) * b, y, spec.grid_traffic_lights);
        }
    }
    for i in 0..n {
        for j in 0..n {
            let here = grid_name(i, j);
            let mut link = |a: &str, c: &str| {
                p.edge(format!("{a}{c}"), a, c, spec.grid_lanes, spec.grid_speed_kmh, 5);
                p.edge(format!("{c}{a}"), c, a, spec.grid_lanes, spec.grid_speed_kmh, 5);
            };
            if i + 1 < n {
                link(&here, &grid_name(i + 1, j));
            }
            if j + 1 < n {
                link(&here, &grid_name(i, j + 1));
            }
        }
    }
}

fn build(spec: &NetworkSpec) -> Plain {
    let mut p = Plain::default();
    match spec.kind {
        NetworkKind::Freeway => {
            let k = spec.freeway_exits;
            let points: Vec<f64> = (1..=k)
                .map(|e| (spec.freeway_length_m * f64::from(e) / f64::from(k + 1) / 10.0).round() * 10.0)
                .collect();
            let at = freeway(&mut p, spec, &points);
            for (e, (node, x)) in at.iter().zip(&points).enumerate() {
                let sink = format!("exit{}", e + 1);
                p.node(&sink, x + 300.0, -120.0, false);
                p.edge(format!("off{}", e + 1), node, &sink, 1, 60.0, 3);
            }
        }
        NetworkKind::Grid => grid(&mut p, spec, 0.0, 0.0, false),
        NetworkKind::Mixed => {
            let n = spec.grid_size;
            let b = spec.grid_block_m;
            let len = spec.freeway_length_m;
            let gx0 = (len * 0.4 / 10.0).round() * 10.0;
            let gx1 = gx0 + f64::from(n - 1) * b;
            let top = -150.0;
            let off1 = gx0 - 300.0;
            let on1 = gx1 + 300.0;
            let off2 = (gx1 + 1500.0).min(len - 400.0).max(on1 + 300.0);
            let at = freeway(&mut p, spec, &[off1, on1, off2]);
            grid(&mut p, spec, gx0, top, true);
            let ramp = 60.0;
            p.edge("off1", &at[0], &grid_name(0, 0), 1, ramp, 3);
            p.edge("on1", &grid_name(n - 1, 0), &at[1], 1, ramp, 3);
            p.curved_edge("off2", &at[2], &grid_name(n - 1, 1), 1, ramp, 3, loop_back(off2, top - b));
        }
        NetworkKind::File => {}
    }
    p
}

/// What the cache key hashes: the spec, the generator and SUMO versions.
fn cache_key(spec: &NetworkSpec, plain: &Plain) -> String {
    let mut h = Sha256::new();
    h.update(format!("b4c-netgen/{GENERATOR_VERSION} sumo/{LIBSUMO_VERSION}\n"));
    h.update(plain.nodes_xml());
    h.update(plain.edges_xml());
    h.update(format!("{spec:?}"));
    let digest = h.finalize();
    digest.iter().take(8).map(|b| format!("{b:02x}")).collect()
}

/// The network file for `spec`: the user's, or a cached generated one
/// under `work_dir`.
pub fn network_file(tools: &SumoTools, spec: &NetworkSpec, work_dir: &Path) -> Result<PathBuf, RoadError> {
    if spec.kind == NetworkKind::File {
        let file = spec.file.clone().ok_or_else(|| RoadError::Network("no network file given".into()))?;
        if !file.is_file() {
            return Err(RoadError::Network(format!("network file {} does not exist", file.display())));
        }
        return Ok(file);
    }
    let plain = build(spec);
    let key = cache_key(spec, &plain);
    let dir = work_dir.join("networks");
    let net = dir.join(format!("{}-{key}.net.xml", spec.kind));
    if net.is_file() {
        return Ok(net);
    }
    fs::create_dir_all(&dir).map_err(|e| RoadError::io(format!("cannot create {}", dir.display()), e))?;
    // The pid is part of the stem, not an extension: `with_extension` below
    // would replace it, and concurrent processes would share a temp file.
    let stem = dir.join(format!(".{}-{key}-{}", spec.kind, std::process::id()));
    let nod = stem.with_extension("nod.xml");
    let edg = stem.with_extension("edg.xml");
    let tmp = stem.with_extension("net.xml");
    fs::write(&nod, plain.nodes_xml()).map_err(|e| RoadError::io(format!("cannot write {}", nod.display()), e))?;
    fs::write(&edg, plain.edges_xml()).map_err(|e| RoadError::io(format!("cannot write {}", edg.display()), e))?;
    let (quarter, half) = plain.tls_offsets();
    let mut shifts: Vec<String> = Vec::new();
    for (flag, ids) in [("--tls.quarter-offset", quarter), ("--tls.half-offset", half)] {
        if !ids.is_empty() {
            shifts.push(flag.into());
            shifts.push(ids.join(","));
        }
    }
    let out = tools
        .command(tools.netconvert())
        .args(&shifts)
        .arg("--node-files")
        .arg(&nod)
        .arg("--edge-files")
        .arg(&edg)
        .args([
            "--no-turnarounds",
            "true",
            "--offset.disable-normalization",
            "true",
            "--tls.default-type",
            "static",
            "--junctions.corner-detail",
            "8",
            "--junctions.limit-turn-speed",
        ])
        .arg(TURN_LATERAL_ACCEL_MS2.to_string())
        .arg("--tls.cycle.time")
        .arg(TLS_CYCLE_S.to_string())
        .args([
            "--no-warnings",
            "true",
            "-o",
        ])
        .arg(&tmp)
        .output()
        .map_err(|e| RoadError::io(format!("cannot run {}", tools.netconvert().display()), e))?;
    let _ = fs::remove_file(&nod);
    let _ = fs::remove_file(&edg);
    if !out.status.success() {
        let _ = fs::remove_file(&tmp);
        return Err(RoadError::Network(format!(
            "netconvert failed: {}",
            crate::sumo::one_line(&String::from_utf8_lossy(&out.stderr))
        )));
    }
    // netconvert exits 0 when its writes fail (a full disk, a write
    // limit): read the file back before it enters the cache, where a cut
    // network would fail every later run.
    if let Err(e) = fs::read_to_string(&tmp).map_err(|e| e.to_string()).and_then(|text| super::network::RoadNet::parse(&text).map(|_| ())) {
        let _ = fs::remove_file(&tmp);
        return Err(RoadError::Network(format!("netconvert wrote an unreadable network (is the disk full?): {}: {e}", tmp.display())));
    }
    fs::rename(&tmp, &net).map_err(|e| RoadError::io(format!("cannot rename into {}", net.display()), e))?;
    Ok(net)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mixed_layout_has_ramps_into_the_grid() {
        let spec = NetworkSpec::default();
        let p = build(&spec);
        for id in ["off1", "on1", "off2", "A0B0", "fw0"] {
            assert!(p.edges.iter().any(|e| e.id == id), "{id}");
        }
        // Deterministic key, and it changes with the parameters.
        let k1 = cache_key(&spec, &p);
        assert_eq!(k1, cache_key(&spec, &build(&spec)));
        let mut other = spec.clone();
        other.grid_lanes = 1;
        assert_ne!(k1, cache_key(&other, &build(&other)));
    }

    /// Headings (degrees) of an edge's segments, end nodes included.
    fn headings_deg(p: &Plain, id: &str) -> Vec<f64> {
        let e = p.edges.iter().find(|e| e.id == id).expect(id);
        let ends = [&e.from, &e.to].map(|n| p.node_xy(n).expect("node"));
        let pts: Vec<[f64; 2]> = std::iter::once(ends[0]).chain(e.shape.iter().copied()).chain(std::iter::once(ends[1])).collect();
        pts.windows(2).map(|w| (w[1][1] - w[0][1]).atan2(w[1][0] - w[0][0]).to_degrees()).collect()
    }

    #[test]
    fn ramps_leave_and_join_at_shallow_angles_and_bend_gently() {
        let p = build(&NetworkSpec::default());
        // The freeway runs east (heading 0).
        for (id, leaving) in [("off1", true), ("on1", false), ("off2", true)] {
            let h = headings_deg(&p, id);
            let at_freeway = if leaving { h[0] } else { h[h.len() - 1] };
            assert!(at_freeway.abs() < 30.0, "{id} meets the freeway at {at_freeway} deg: {h:?}");
            for w in h.windows(2) {
                let turn = (w[1] - w[0] + 540.0) % 360.0 - 180.0;
                assert!(turn.abs() <= 16.0, "{id} bends {turn} deg at once: {h:?}");
            }
        }
    }
}
