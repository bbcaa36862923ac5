//! The detector on hand-made roads and trajectories.

use super::*;
use crate::road::network::Polyline;

const DT_S: f64 = 0.04;

fn pts(p: &[[f64; 2]]) -> String {
    p.iter().map(|q| format!("{:.3},{:.3}", q[0], q[1])).collect::<Vec<_>>().join(" ")
}

/// A quarter circle (left turn) from `a`, heading east, to heading north.
fn arc(centre: [f64; 2], radius: f64, n: usize) -> Vec<[f64; 2]> {
    (0..=n)
        .map(|k| {
            let a = std::f64::consts::FRAC_PI_2 * k as f64 / n as f64;
            [centre[0] + radius * a.sin(), centre[1] - radius * a.cos()]
        })
        .collect()
}

/// Two-lane eastbound road E1 (x 0-100) and E2 (x 110-290) joined by a
/// straight junction J1, then a left turn at J2 onto northbound E3 (from
/// y 10), and a one-lane edge B that bends through 90 degrees on its own.
/// Lane 0 is the rightmost: y = -4.8 eastbound, x = 304.8 northbound.
fn road() -> RoadNet {
    let lane = |id: &str, idx: u32, shape: &[[f64; 2]]| {
        format!(r#"<lane id="{id}" index="{idx}" speed="13.89" width="3.2" shape="{}"/>"#, pts(shape))
    };
    let ys = [-4.8, -1.6];
    let xs = [304.8, 301.6];
    let mut x = String::from(r#"<net><location netOffset="0,0" projParameter="!"/>"#);
    x += r#"<edge id=":J1_0" function="internal">"#;
    for (i, y) in ys.iter().enumerate() {
        x += &lane(&format!(":J1_0_{i}"), i as u32, &[[100.0, *y], [110.0, *y]]);
    }
    x += "</edge>";
    x += r#"<edge id=":J2_0" function="internal">"#;
    for (i, (y, xe)) in ys.iter().zip(xs).enumerate() {
        // A quarter circle from (290, y) to (xe, 10).
        let r = xe - 290.0;
        x += &lane(&format!(":J2_0_{i}"), i as u32, &arc([290.0, y + r], r, 12));
    }
    x += "</edge>";
    x += r#"<edge id="E1" from="J0" to="J1">"#;
    for (i, y) in ys.iter().enumerate() {
        x += &lane(&format!("E1_{i}"), i as u32, &[[0.0, *y], [100.0, *y]]);
    }
    x += r#"</edge><edge id="E2" from="J1" to="J2">"#;
    for (i, y) in ys.iter().enumerate() {
        x += &lane(&format!("E2_{i}"), i as u32, &[[110.0, *y], [290.0, *y]]);
    }
    x += r#"</edge><edge id="E3" from="J2" to="J3">"#;
    for (i, xe) in xs.iter().enumerate() {
        x += &lane(&format!("E3_{i}"), i as u32, &[[*xe, 10.0], [*xe, 300.0]]);
    }
    x += r#"</edge><edge id="B" from="K0" to="K1">"#;
    let mut bend = vec![[0.0, 500.0]];
    bend.extend(arc([100.0, 600.0], 100.0, 24));
    bend.push([200.0, 800.0]);
    x += &lane("B_0", 0, &bend);
    x += "</edge>";
    for (id, px, py) in [("J0", 0.0, 0.0), ("J1", 105.0, 0.0), ("J2", 300.0, 0.0), ("J3", 303.0, 300.0), ("K0", 0.0, 500.0), ("K1", 200.0, 800.0)] {
        x += &format!(r#"<junction id="{id}" type="priority" x="{px}" y="{py}"/>"#);
    }
    for i in 0..2 {
        x += &format!(r#"<connection from="E1" to="E2" fromLane="{i}" toLane="{i}" via=":J1_0_{i}" dir="s"/>"#);
        x += &format!(r#"<connection from=":J1_0" to="E2" fromLane="{i}" toLane="{i}" dir="s"/>"#);
        x += &format!(r#"<connection from="E2" to="E3" fromLane="{i}" toLane="{i}" via=":J2_0_{i}" dir="l"/>"#);
        x += &format!(r#"<connection from=":J2_0" to="E3" fromLane="{i}" toLane="{i}" dir="l"/>"#);
    }
    x += "</net>";
    RoadNet::parse(&x).expect("the test network parses")
}

/// A track at `speed_ms` along `path` (dense points), `lateral(s)` metres
/// to the left of it at arc length s.
fn drive(path: &[[f64; 2]], speed_ms: f64, lateral: impl Fn(f64) -> f64) -> Vec<TrackPoint> {
    let line = Polyline::new(path.to_vec());
    let n = (line.length() / (speed_ms * DT_S)) as usize;
    let pos = |s: f64| {
        let (p, h) = line.at(s);
        let off = lateral(s);
        [p[0] - off * h.sin(), p[1] + off * h.cos()]
    };
    (0..n)
        .map(|k| {
            let s = k as f64 * speed_ms * DT_S;
            let (a, b) = (pos(s), pos(s + 0.1));
            TrackPoint { time_s: k as f64 * DT_S, xy_m: a, heading_rad: (b[1] - a[1]).atan2(b[0] - a[0]), speed_ms }
        })
        .collect()
}

/// The right lane's centre line along E1, E2, the turn and E3.
fn right_lane_path() -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = (0..=290).map(|x| [f64::from(x), -4.8]).collect();
    // Dense: the track's heading is the polyline's, and a coarse arc
    // would turn in steps.
    p.extend(arc([290.0, 10.0], 14.8, 240).into_iter().skip(1));
    p.extend((11..=290).map(|y| [304.8, f64::from(y)]));
    p
}

/// A cosine move of one lane (3.2 m) to the left over 40 m from `s0`.
fn change_left_at(s0: f64) -> impl Fn(f64) -> f64 {
    move |s| {
        let tau = ((s - s0) / 40.0).clamp(0.0, 1.0);
        3.2 * 0.5 * (1.0 - (std::f64::consts::PI * tau).cos())
    }
}

#[test]
fn a_lane_change_across_an_edge_boundary_is_one_change_left() {
    // The move is centred on the junction between E1 and E2 (x 100-110).
    let track = drive(&right_lane_path()[..=280], 10.0, change_left_at(85.0));
    let d = detect(&road(), &track);
    let changes: Vec<&Detected> = d.iter().filter(|x| x.maneuver != Maneuver::LTurn).collect();
    assert_eq!(changes.len(), 1, "{d:?}");
    assert_eq!(changes[0].maneuver, Maneuver::LChange);
    // The lateral motion starts at s = 85 m, 8.5 s in.
    assert!((changes[0].start_s - 8.5).abs() <= 0.1, "{d:?}");
    assert!(changes[0].end_frame > changes[0].key_frame);
}

// Default seed 10 of the soak: the car began a change at 9 m/s, stopped
// 1.1 m across behind the queue in the lane it entered, stood 10 s and
// finished the change at a crawl; the detector took the crawl for the
// whole change, 14 s after its start, and no intention explained it.
#[test]
fn a_change_that_stalls_half_way_is_one_change_from_its_first_motion() {
    let path = right_lane_path();
    let mut track = Vec::new();
    let mut t_s = 0.0;
    let mut s_m: f64 = 120.0;
    let lateral = change_left_at(140.0);
    let line = Polyline::new(path.clone());
    let mut push = |s_m: f64, speed_ms: f64, t_s: f64| {
        let at = |s: f64| {
            let (p, h) = line.at(s);
            let off = lateral(s);
            [p[0] - off * h.sin(), p[1] + off * h.cos()]
        };
        let (a, b) = (at(s_m), at(s_m + 0.1));
        track.push(TrackPoint { time_s: t_s, xy_m: a, heading_rad: (b[1] - a[1]).atan2(b[0] - a[0]), speed_ms });
    };
    // 9 m/s to 150 m (a quarter of the move), brake to a stand by 155 m,
    // stand 10 s, creep at 1 m/s to the end of the move and on.
    while s_m < 150.0 {
        push(s_m, 9.0, t_s);
        s_m += 9.0 * DT_S;
        t_s += DT_S;
    }
    let mut v: f64 = 9.0;
    while v > 0.0 {
        push(s_m, v, t_s);
        s_m += v * DT_S;
        v -= 8.1 * DT_S;
        t_s += DT_S;
    }
    for _ in 0..250 {
        push(s_m, 0.0, t_s);
        t_s += DT_S;
    }
    while s_m < 200.0 {
        push(s_m, 1.0, t_s);
        s_m += 1.0 * DT_S;
        t_s += DT_S;
    }
    let d = detect(&road(), &track);
    assert_eq!(d.len(), 1, "{d:?}");
    assert_eq!(d[0].maneuver, Maneuver::LChange);
    // The move starts at s = 140 m: (140 - 120) / 9 s in.
    assert!((d[0].start_s - 20.0 / 9.0).abs() <= 0.2, "{d:?}");
}

#[test]
fn a_lane_change_on_one_edge_and_back_are_two_changes() {
    let track = drive(&right_lane_path()[..=280], 10.0, |s| change_left_at(130.0)(s) - change_left_at(200.0)(s));
    let d = detect(&road(), &track);
    let kinds: Vec<Maneuver> = d.iter().map(|x| x.maneuver).collect();
    assert_eq!(kinds, vec![Maneuver::LChange, Maneuver::RChange], "{d:?}");
    assert!((d[0].start_s - 13.0).abs() <= 0.1 && (d[1].start_s - 20.0).abs() <= 0.1, "{d:?}");
}

#[test]
fn a_turn_through_a_junction_is_a_turn_and_a_straight_junction_is_nothing() {
    let track = drive(&right_lane_path(), 8.0, |_| 0.0);
    let d = detect(&road(), &track);
    assert_eq!(d.len(), 1, "{d:?}");
    assert_eq!(d[0].maneuver, Maneuver::LTurn);
    // The arc starts at x = 290: 290 m at 8 m/s.
    assert!((d[0].start_s - 290.0 / 8.0).abs() <= 0.2, "{d:?}");
    assert!(d[0].key_frame > d[0].start_frame);
}

#[test]
fn a_crawl_through_a_coarse_junction_starts_the_turn_at_its_first_corner() {
    // The arc as 6 straight pieces: the heading steps at each corner, and
    // at 2.5 m/s the corners come 1.55 s apart, the yaw rate near 0
    // between them.
    let mut path: Vec<[f64; 2]> = (0..=290).map(|x| [f64::from(x), -4.8]).collect();
    path.extend(arc([290.0, 10.0], 14.8, 6).into_iter().skip(1));
    path.extend((11..=290).map(|y| [304.8, f64::from(y)]));
    let track = drive(&path, 2.5, |_| 0.0);
    let d = detect(&road(), &track);
    assert_eq!(d.len(), 1, "{d:?}");
    assert_eq!(d[0].maneuver, Maneuver::LTurn);
    // The first corner is at x = 290 (116 s), not the last one, 6 s later.
    assert!((d[0].start_s - 290.0 / 2.5).abs() <= 0.3, "{d:?}");
}

/// Along the right lane's path, onto the left lane over the turn's arc
/// (s 290-313) and back onto the right lane from `back_s` over 20 m; none
/// if `back_s` is past the end.
fn swing_in_the_turn(back_s: f64) -> impl Fn(f64) -> f64 {
    move |s| {
        let over = 3.2 * ((s - 290.0) / 23.0).clamp(0.0, 1.0);
        let tau = ((s - back_s) / 20.0).clamp(0.0, 1.0);
        over * (1.0 - 0.5 * (1.0 - (std::f64::consts::PI * tau).cos()))
    }
}

#[test]
fn a_lane_crossed_in_a_turn_and_regained_just_after_is_the_turns() {
    let track = drive(&right_lane_path(), 8.0, swing_in_the_turn(318.0));
    let d = detect(&road(), &track);
    let kinds: Vec<Maneuver> = d.iter().map(|x| x.maneuver).collect();
    assert_eq!(kinds, vec![Maneuver::LTurn], "{d:?}");
    // Regained much later, the move back is a lane change of its own, and
    // so is the crossing in the junction.
    let track = drive(&right_lane_path(), 8.0, swing_in_the_turn(400.0));
    let kinds: Vec<Maneuver> = detect(&road(), &track).iter().map(|x| x.maneuver).collect();
    assert_eq!(kinds.iter().filter(|m| **m == Maneuver::LTurn).count(), 1, "{kinds:?}");
    assert!(kinds.contains(&Maneuver::LChange) && kinds.contains(&Maneuver::RChange), "{kinds:?}");
}

#[test]
fn a_bend_of_one_road_is_no_turn() {
    let mut bend = vec![[0.0, 500.0]];
    bend.extend(arc([100.0, 600.0], 100.0, 96));
    bend.push([200.0, 800.0]);
    let track = drive(&bend, 15.0, |_| 0.0);
    let heading_change = wrap_angle(track[track.len() - 1].heading_rad - track[0].heading_rad);
    assert!(heading_change > 1.4, "the bend turns through {heading_change} rad");
    assert_eq!(detect(&road(), &track), vec![]);
}

#[test]
fn wobbling_on_a_marking_is_no_lane_change() {
    // Half a lane over, just across the marking and back within 0.6 s.
    let track = drive(&right_lane_path()[..=280], 10.0, |s| {
        let tau = ((s - 150.0) / 6.0).clamp(0.0, 1.0);
        2.0 * (std::f64::consts::PI * tau).sin()
    });
    assert_eq!(detect(&road(), &track), vec![]);
}

#[test]
fn the_check_counts_unlabelled_maneuvers_and_straight_overlaps() {
    let lc = Detected { maneuver: Maneuver::LChange, start_frame: 300, start_s: 12.0, key_frame: 350, end_frame: 400 };
    let turn = Detected { maneuver: Maneuver::RTurn, start_frame: 1000, start_s: 40.0, key_frame: 1050, end_frame: 1050 };
    let detected = [lc, turn];
    // The change labelled 0.1 s off, the turn not at all (a label of the
    // wrong kind does not count).
    let labels = [(Maneuver::LChange, 12.1), (Maneuver::LTurn, 40.0)];
    // Straight episodes ending at 320 (over the change's start), 580 (its
    // 6 s start 30 frames, 1.2 s, after the change ends), 700 (start 6 s
    // after) and 1100 (over the turn).
    let c = check(&detected, &labels, &[320, 580, 700, 1100]);
    assert_eq!(c, Check { physical_maneuvers: 2, unlabelled_maneuvers: 1, straight_overlaps: 3 });
    let c = check(&detected, &[(Maneuver::LChange, 12.3), (Maneuver::RTurn, 39.9)], &[700]);
    assert_eq!(c, Check { physical_maneuvers: 2, unlabelled_maneuvers: 1, straight_overlaps: 0 });
}

