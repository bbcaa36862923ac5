//! The road network as b4c reads it from the `.net.xml`: lanes with their
//! centre lines, the connections between them (through the junctions'
//! internal lanes) and the junctions. The ego's path following, the outside
//! stream and the labels use it; SUMO is not asked for geometry.

use std::collections::{BTreeSet, HashMap};
use std::path::Path;

use super::error::RoadError;

/// A centre line: points and cumulative arc length.
#[derive(Debug, Clone, PartialEq)]
pub struct Polyline {
    pub points: Vec<[f64; 2]>,
    /// `s[i]`: arc length at `points[i]`.
    pub s: Vec<f64>,
    /// Heading of segment `i` (points `i` to `i + 1`), computed once: the
    /// controller's bend look-ahead reads about 120 headings a frame, and
    /// their atan2 was most of its time.
    headings: Vec<f64>,
}

/// Where a point projects on a polyline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Arc length of the foot point, clamped to the line.
    pub s: f64,
    /// Signed distance, positive to the left of the direction of travel.
    pub lateral_m: f64,
    /// Heading of the segment (radians, counter-clockwise from east).
    pub heading_rad: f64,
    /// Segment index.
    pub segment: usize,
}

impl Polyline {
    pub fn new(points: Vec<[f64; 2]>) -> Polyline {
        let mut s = Vec::with_capacity(points.len());
        let mut acc = 0.0;
        for (i, p) in points.iter().enumerate() {
            if i > 0 {
                let q = points[i - 1];
                acc += ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
            }
            s.push(acc);
        }
        let headings = points.windows(2).map(|w| (w[1][1] - w[0][1]).atan2(w[1][0] - w[0][0])).collect();
        Polyline { points, s, headings }
    }

    pub fn length(&self) -> f64 {
        self.s.last().copied().unwrap_or(0.0)
    }

    /// The segment holding arc length `s` (the end segments past the
    /// ends); `None` with fewer than two points.
    fn segment_at(&self, s: f64) -> Option<usize> {
        let n = self.points.len();
        if n < 2 {
            return None;
        }
        Some(match self.s.binary_search_by(|v| v.total_cmp(&s)) {
            Ok(i) => i.min(n - 2),
            Err(i) => i.saturating_sub(1).min(n - 2),
        })
    }

    /// Point and heading at arc length `s` (clamped; extrapolated past the
    /// ends along the end segments).
    pub fn at(&self, s: f64) -> ([f64; 2], f64) {
        let Some(i) = self.segment_at(s) else {
            return (self.points.first().copied().unwrap_or([0.0, 0.0]), 0.0);
        };
        let h = self.headings[i];
        let ds = s - self.s[i];
        let a = self.points[i];
        ([a[0] + ds * h.cos(), a[1] + ds * h.sin()], h)
    }

    /// Heading at arc length `s`, as [`Polyline::at`] gives it.
    pub fn heading_at(&self, s: f64) -> f64 {
        self.segment_at(s).map_or(0.0, |i| self.headings[i])
    }

    /// Nearest foot point of `p`.
    pub fn project(&self, p: [f64; 2]) -> Projection {
        let mut best = Projection { s: 0.0, lateral_m: f64::INFINITY, heading_rad: 0.0, segment: 0 };
        let mut best_d2 = f64::INFINITY;
        for i in 0..self.points.len().saturating_sub(1) {
            let (a, b) = (self.points[i], self.points[i + 1]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let len2 = dx * dx + dy * dy;
            if len2 <= 0.0 {
                continue;
            }
            let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0);
            let f = [a[0] + t * dx, a[1] + t * dy];
            let d2 = (p[0] - f[0]).powi(2) + (p[1] - f[1]).powi(2);
            if d2 < best_d2 {
                best_d2 = d2;
                let len = len2.sqrt();
                let cross = (dx * (p[1] - a[1]) - dy * (p[0] - a[0])) / len;
                best = Projection {
                    s: self.s[i] + t * len,
                    lateral_m: cross,
                    heading_rad: dy.atan2(dx),
                    segment: i,
                };
            }
        }
        best
    }

    /// Signed curvature (1/m) around arc length `s`, from the heading change
    /// over a window of `half_window_m` each side.
    pub fn curvature(&self, s: f64, half_window_m: f64) -> f64 {
        let h0 = self.heading_at(s - half_window_m);
        let h1 = self.heading_at(s + half_window_m);
        wrap_angle(h1 - h0) / (2.0 * half_window_m)
    }
}

/// An angle in (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

#[derive(Debug, Clone)]
pub struct Lane {
    pub id: String,
    pub edge: usize,
    /// 0 = rightmost.
    pub index: u32,
    pub speed_ms: f64,
    pub width_m: f64,
    pub shape: Polyline,
}

#[derive(Debug, Clone)]
pub struct Edge {
    pub id: String,
    /// Junction ids; empty for internal edges.
    pub from: String,
    pub to: String,
    pub internal: bool,
    /// Lane indices into [`RoadNet::lanes`], by lane index (rightmost first).
    pub lanes: Vec<usize>,
}

/// Lane `from` leads to lane `to` (both on normal edges) through `via`
/// (the junction's internal lanes, in order).
#[derive(Debug, Clone)]
pub struct Connection {
    pub from: usize,
    pub to: usize,
    pub via: Vec<usize>,
    /// SUMO's direction: 's' straight, 'l'/'r' left/right, 'L'/'R'
    /// partially, 't' turnaround.
    pub dir: char,
}

#[derive(Debug, Clone)]
pub struct Junction {
    pub id: String,
    pub xy: [f64; 2],
    pub kind: String,
    /// Distinct neighbouring junctions over normal edges: 2 on a plain road
    /// joint, 3 or more at an intersection (or a ramp's fork).
    pub degree: usize,
}

impl Junction {
    /// Counts for the intersection flag of the outside stream.
    pub fn is_intersection(&self) -> bool {
        self.degree >= 3
    }
}

#[derive(Debug, Clone)]
pub struct RoadNet {
    pub lanes: Vec<Lane>,
    pub edges: Vec<Edge>,
    pub junctions: Vec<Junction>,
    pub connections: Vec<Connection>,
    lane_by_id: HashMap<String, usize>,
    edge_by_id: HashMap<String, usize>,
    junction_by_id: HashMap<String, usize>,
    /// Connection indices by their `from` lane.
    from_lane: Vec<Vec<usize>>,
    /// The network's projection, `!` for none.
    pub projection: String,
    /// `netOffset`: network coordinates = projected - offset... SUMO adds
    /// it when projecting; kept for the geo conversion.
    pub net_offset: [f64; 2],
}

fn parse_shape(text: &str) -> Option<Vec<[f64; 2]>> {
    text.split_whitespace()
        .map(|pt| {
            let mut it = pt.split(',');
            let x = it.next()?.parse().ok()?;
            let y = it.next()?.parse().ok()?;
            Some([x, y])
        })
        .collect()
}

/// A `<connection>` as written: from edge, from lane index, to edge, to
/// lane index, the internal lane it goes via, and its direction.
type RawConnection = (String, usize, String, usize, Option<String>, char);

impl RoadNet {
    pub fn load(path: &Path) -> Result<RoadNet, RoadError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| RoadError::Network(format!("cannot read {}: {e}", path.display())))?;
        RoadNet::parse(&text).map_err(|e| RoadError::Network(format!("{}: {e}", path.display())))
    }

    pub fn parse(text: &str) -> Result<RoadNet, String> {
        let doc = roxmltree::Document::parse(text).map_err(|e| format!("not a SUMO network: {e}"))?;
        let root = doc.root_element();
        if root.tag_name().name() != "net" {
            return Err(format!("root element is <{}>, not <net>", root.tag_name().name()));
        }
        let mut net = RoadNet {
            lanes: Vec::new(),
            edges: Vec::new(),
            junctions: Vec::new(),
            connections: Vec::new(),
            lane_by_id: HashMap::new(),
            edge_by_id: HashMap::new(),
            junction_by_id: HashMap::new(),
            from_lane: Vec::new(),
            projection: "!".into(),
            net_offset: [0.0, 0.0],
        };
        let raw = net.read_elements(&doc)?;
        if net.edges.iter().all(|e| e.internal) {
            return Err("the network has no roads".into());
        }
        net.link_connections(&raw);
        net.index_connections();
        Ok(net)
    }

    /// Reads the location, edges (with their lanes) and junctions into the
    /// network; returns the connections as written, linked once every lane
    /// is known.
    fn read_elements(&mut self, doc: &roxmltree::Document<'_>) -> Result<Vec<RawConnection>, String> {
        let net = self;
        let root = doc.root_element();
        let attr = |n: roxmltree::Node, a: &str| -> Result<String, String> {
            n.attribute(a)
                .map(str::to_string)
                .ok_or_else(|| format!("<{}> without {a} (line {})", n.tag_name().name(), doc.text_pos_at(n.range().start).row))
        };
        let num = |n: roxmltree::Node, a: &str, default: Option<f64>| -> Result<f64, String> {
            match n.attribute(a) {
                Some(v) => v.parse().map_err(|_| format!("bad {a}={v:?}")),
                None => default.ok_or_else(|| format!("<{}> without {a}", n.tag_name().name())),
            }
        };
        let mut raw = Vec::new();
        for n in root.children().filter(|n| n.is_element()) {
            match n.tag_name().name() {
                "location" => {
                    net.projection = n.attribute("projParameter").unwrap_or("!").to_string();
                    if let Some(off) = n.attribute("netOffset").and_then(parse_shape) {
                        if let Some(o) = off.first() {
                            net.net_offset = *o;
                        }
                    }
                }
                "edge" => {
                    let id = attr(n, "id")?;
                    let internal = n.attribute("function") == Some("internal");
                    let e = net.edges.len();
                    let mut lanes = Vec::new();
                    for l in n.children().filter(|c| c.has_tag_name("lane")) {
                        let shape = parse_shape(&attr(l, "shape")?).ok_or("bad lane shape")?;
                        let lane = Lane {
                            id: attr(l, "id")?,
                            edge: e,
                            index: num(l, "index", None)? as u32,
                            speed_ms: num(l, "speed", None)?,
                            width_m: num(l, "width", Some(3.2))?,
                            shape: Polyline::new(shape),
                        };
                        net.lane_by_id.insert(lane.id.clone(), net.lanes.len());
                        lanes.push(net.lanes.len());
                        net.lanes.push(lane);
                    }
                    lanes.sort_by_key(|&l| net.lanes[l].index);
                    net.edge_by_id.insert(id.clone(), e);
                    net.edges.push(Edge {
                        id,
                        from: n.attribute("from").unwrap_or("").into(),
                        to: n.attribute("to").unwrap_or("").into(),
                        internal,
                        lanes,
                    });
                }
                "junction" => {
                    let kind = attr(n, "type")?;
                    if kind == "internal" {
                        continue;
                    }
                    let id = attr(n, "id")?;
                    net.junction_by_id.insert(id.clone(), net.junctions.len());
                    net.junctions.push(Junction {
                        id,
                        xy: [num(n, "x", None)?, num(n, "y", None)?],
                        kind,
                        degree: 0,
                    });
                }
                "connection" => raw.push((
                    attr(n, "from")?,
                    num(n, "fromLane", None)? as usize,
                    attr(n, "to")?,
                    num(n, "toLane", None)? as usize,
                    n.attribute("via").map(str::to_string),
                    n.attribute("dir").and_then(|d| d.chars().next()).unwrap_or('s'),
                )),
                _ => {}
            }
        }
        Ok(raw)
    }

    /// Each connection from a normal lane to a normal lane, with the chain of
    /// internal lanes it runs through.
    fn link_connections(&mut self, raw: &[RawConnection]) {
        let net = self;
        let lane_of = |net: &RoadNet, edge: &str, idx: usize| -> Option<usize> {
            net.edge_by_id.get(edge).and_then(|&e| net.edges[e].lanes.get(idx).copied())
        };
        // Internal lane -> the next lane after it (internal or normal).
        let mut internal_next: HashMap<usize, usize> = HashMap::new();
        let mut normal = Vec::new();
        for (fe, fl, te, tl, via, dir) in raw {
            let (Some(from), Some(to)) = (lane_of(net, fe, *fl), lane_of(net, te, *tl)) else {
                continue;
            };
            let via = via.as_deref().and_then(|v| net.lane_by_id.get(v).copied());
            if net.edges[net.lanes[from].edge].internal {
                internal_next.insert(from, via.unwrap_or(to));
            } else {
                normal.push((from, to, via, *dir));
            }
        }
        for (from, to, via, dir) in normal {
            if net.edges[net.lanes[to].edge].internal {
                continue;
            }
            let mut chain = Vec::new();
            let mut cur = via;
            while let Some(l) = cur {
                if chain.len() > 8 || chain.contains(&l) || !net.edges[net.lanes[l].edge].internal {
                    break;
                }
                chain.push(l);
                cur = internal_next.get(&l).copied();
            }
            net.connections.push(Connection { from, to, via: chain, dir });
        }
    }

    /// The connections by the lane they leave, and each junction's degree
    /// (how many junctions roads join it to).
    fn index_connections(&mut self) {
        let net = self;
        net.from_lane = vec![Vec::new(); net.lanes.len()];
        for (i, c) in net.connections.iter().enumerate() {
            net.from_lane[c.from].push(i);
        }
        let mut neighbours: HashMap<&str, BTreeSet<&str>> = HashMap::new();
        for e in net.edges.iter().filter(|e| !e.internal) {
            neighbours.entry(&e.from).or_default().insert(&e.to);
            neighbours.entry(&e.to).or_default().insert(&e.from);
        }
        let degrees: Vec<usize> =
            net.junctions.iter().map(|j| neighbours.get(j.id.as_str()).map_or(0, BTreeSet::len)).collect();
        for (j, d) in net.junctions.iter_mut().zip(degrees) {
            j.degree = d;
        }
    }

    pub fn lane_id(&self, id: &str) -> Option<usize> {
        self.lane_by_id.get(id).copied()
    }
    pub fn edge_id(&self, id: &str) -> Option<usize> {
        self.edge_by_id.get(id).copied()
    }
    pub fn junction(&self, id: &str) -> Option<&Junction> {
        self.junction_by_id.get(id).map(|&j| &self.junctions[j])
    }

    /// Connections leaving a lane.
    pub fn connections_from(&self, lane: usize) -> impl Iterator<Item = &Connection> {
        self.from_lane[lane].iter().map(|&c| &self.connections[c])
    }

    /// Edges reachable from an edge (any lane), with the direction of the
    /// first connection found, sorted by edge index.
    pub fn next_edges(&self, edge: usize) -> Vec<(usize, char)> {
        let mut out: Vec<(usize, char)> = Vec::new();
        for &l in &self.edges[edge].lanes {
            for c in self.connections_from(l) {
                let e = self.lanes[c.to].edge;
                if !out.iter().any(|(x, _)| *x == e) {
                    out.push((e, c.dir));
                }
            }
        }
        out.sort();
        out
    }

    /// The connection from `lane` into edge `to_edge`, if this lane has one.
    pub fn connection_to_edge(&self, lane: usize, to_edge: usize) -> Option<&Connection> {
        self.connections_from(lane).find(|c| self.lanes[c.to].edge == to_edge)
    }

    /// Normal edges that can be driven forever (they reach a cycle): the
    /// ego's random walk keeps to them, so it never meets a dead end.
    pub fn live_edges(&self) -> Vec<bool> {
        let mut live: Vec<bool> = self.edges.iter().map(|e| !e.internal).collect();
        loop {
            let mut changed = false;
            for e in 0..self.edges.len() {
                if live[e] && !self.next_edges(e).iter().any(|&(n, d)| live[n] && d != 't') {
                    live[e] = false;
                    changed = true;
                }
            }
            if !changed {
                return live;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_is_signed_left_positive() {
        let p = Polyline::new(vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]);
        assert_eq!(p.length(), 20.0);
        let a = p.project([5.0, 1.0]);
        assert!((a.s - 5.0).abs() < 1e-12 && (a.lateral_m - 1.0).abs() < 1e-12);
        let b = p.project([11.0, 5.0]);
        assert!((b.s - 15.0).abs() < 1e-12 && (b.lateral_m + 1.0).abs() < 1e-12);
        let (pt, h) = p.at(15.0);
        assert!((pt[0] - 10.0).abs() < 1e-12 && (pt[1] - 5.0).abs() < 1e-12);
        assert!((h - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!(p.curvature(10.0, 2.0) > 0.0);
    }

    #[test]
    fn bad_networks_are_errors() {
        assert!(RoadNet::parse("").is_err());
        assert!(RoadNet::parse("<net></net>").is_err());
        assert!(RoadNet::parse("<routes/>").is_err());
        assert!(RoadNet::parse("<net><edge id=\"a\"><lane id=\"a_0\" index=\"0\" speed=\"x\" shape=\"0,0 1,0\"/></edge></net>").is_err());
    }
}
