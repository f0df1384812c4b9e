//! Builds the MJCF of one simulation: an arm's model file plus the task scene.
//!
//! Pure text composition, no MuJoCo: the arm's MJCF is kept as written, and three things are
//! inserted: the peg (hanging from the flange site through the F/T site), the mounting frame
//! of the robot base, and the scene (table, hole block, physics options, sensors). The hole is
//! a polygon of convex boxes so MuJoCo's convex collision handles it exactly.

use crate::config::{RobotProfile, TaskConfig};
use crate::error::{Error, Result};
use crate::sim::render;

/// Names of what the scene adds, looked up by `physics.rs`.
pub const PEG_BODY: &str = "peg";
pub const PEG_GEOM: &str = "peg";
pub const PEG_TIP_SITE: &str = "peg_tip";
pub const FT_SITE: &str = "ft";
pub const FT_FORCE_SENSOR: &str = "ft_force";
pub const FT_TORQUE_SENSOR: &str = "ft_torque";
/// Prefix of every geom of the hole block (walls, floor, top plates).
pub const HOLE_GEOM_PREFIX: &str = "hole_";

/// Hole top centre in the world frame (m): the robot mount applied to `hole.position`.
pub fn hole_in_world(profile: &RobotProfile, task: &TaskConfig) -> [f64; 3] {
    let [x, y, z] = task.hole.position;
    let (s, c) = profile.mount_yaw.sin_cos();
    let m = profile.mount_pos;
    [m[0] + c * x - s * y, m[1] + s * x + c * y, m[2] + z]
}

fn model_error(profile: &RobotProfile, message: String) -> Error {
    Error::Model {
        path: profile.model.clone(),
        message,
    }
}

/// Byte index just past the element that starts at `start` (`<tag .../>` or `<tag>…</tag>`).
fn element_end(xml: &str, start: usize, tag: &str) -> Option<usize> {
    let open_end = start + xml[start..].find('>')?;
    if xml[..open_end].ends_with('/') {
        return Some(open_end + 1);
    }
    let close = format!("</{tag}>");
    let close_at = open_end + xml[open_end..].find(&close)?;
    Some(close_at + close.len())
}

fn find_unique(xml: &str, needle: &str) -> std::result::Result<usize, String> {
    let mut hits = xml.match_indices(needle);
    match (hits.next(), hits.next()) {
        (Some((i, _)), None) => Ok(i),
        (None, _) => Err(format!("no `{needle}` found")),
        (Some(_), Some(_)) => Err(format!("`{needle}` appears more than once")),
    }
}

fn fmt3(v: [f64; 3]) -> String {
    format!("{} {} {}", v[0], v[1], v[2])
}

/// Colours, chosen to tell the parts apart in a picture (they do not touch the physics): a
/// bright orange peg, a blue hole block, a wooden table; the arms are light grey (their own
/// MJCF).
const PEG_RGBA: &str = "1 0.5 0.05 1";
const HOLE_RGBA: &str = "0.25 0.5 0.95 1";
/// Geom group of the hole block's half toward −y, the side the close camera of `render.rs`
/// looks from: that camera hides it (a cutaway), so the peg stays in sight down the hole.
/// Groups only choose what is drawn (MuJoCo infers no mass from the static scene), so the
/// physics is the same.
pub const CUTAWAY_GROUP: usize = 3;
const TABLE_RGBA: &str = "0.6 0.5 0.4 1";

/// The scene's collision flags. Multi-contact CCD gives the peg's side a line of contacts on a
/// wall box, so it can tilt and jam as a real peg does. MuJoCo's native CCD (its default) with
/// multi-contact reports a phantom 20 mm penetration for a cylinder that touches a box's face at
/// some orientations: a 3,000 N spike within one physics step, deep in the hole
/// (docs/experiments.md, 2026-12-17). libccd's MPR with the same multi-contact does not.
pub const COLLISION_FLAGS: &str = r#"multiccd="enable" nativeccd="disable""#;

/// Radius of the rounded bottom edge of the peg (m): a 0.25 mm fillet.
pub const PEG_EDGE_RADIUS: f64 = 0.00025;
/// Number of spheres that model the rounded bottom edge.
pub const PEG_EDGE_SPHERES: usize = 16;

/// The peg: a cylinder whose bottom edge is rounded by a ring of small spheres. A flat
/// cylinder resting on a flat face gets a single, arbitrarily placed contact from the convex
/// collider; the ring gives one contact per sphere on the face, so the contact moment shows
/// where the peg overhangs the hole. The cylinder stops at the spheres' centres, so its flat
/// bottom never touches (the ring carries the load; the peg's centre is open).
fn peg_xml(task: &TaskConfig) -> String {
    let p = &task.physics;
    let r = 0.5 * task.peg.diameter;
    let len = task.peg.length;
    let m = task.peg.mass;
    let e = PEG_EDGE_RADIUS;
    // Solid cylinder inertia about its centre.
    let ixx = m * (3.0 * r * r + len * len) / 12.0;
    let izz = 0.5 * m * r * r;
    let contact = format!(
        r#"contype="1" conaffinity="0" condim="3" friction="{} 0.005 0.0001" solref="{} {}" solimp="{} {} {}" rgba="{PEG_RGBA}""#,
        p.friction, p.solref[0], p.solref[1], p.solimp[0], p.solimp[1], p.solimp[2]
    );
    let body_half = 0.5 * (len - e);
    let mut edge = String::new();
    for k in 0..PEG_EDGE_SPHERES {
        let a = std::f64::consts::TAU * k as f64 / PEG_EDGE_SPHERES as f64;
        edge += &format!(
            "  <geom name=\"{PEG_GEOM}_edge{k}\" type=\"sphere\" size=\"{e}\" pos=\"{} {} {}\" {contact}/>\n",
            (r - e) * a.cos(),
            (r - e) * a.sin(),
            len - e
        );
    }
    format!(
        r#"
<body name="{PEG_BODY}">
  <inertial pos="0 0 {half}" mass="{m}" diaginertia="{ixx} {ixx} {izz}"/>
  <site name="{FT_SITE}" size="0.004" rgba="0 1 0 1"/>
  <geom name="{PEG_GEOM}" type="cylinder" size="{r} {body_half}" pos="0 0 {body_half}" {contact}/>
{edge}  <site name="{PEG_TIP_SITE}" pos="0 0 {len}" size="0.002" rgba="0 0 1 1"/>
</body>"#,
        half = 0.5 * len,
    )
}

/// The hole block: `sides` wall boxes whose inner faces are tangent to the hole's radius,
/// a floor, and four top plates that extend the top face to a 0.2 m square, on a table.
fn scene_xml(task: &TaskConfig, hole: [f64; 3]) -> String {
    let p = &task.physics;
    let contact = format!(
        r#"contype="0" conaffinity="1" condim="3" friction="{} 0.005 0.0001" solref="{} {}" solimp="{} {} {}""#,
        p.friction, p.solref[0], p.solref[1], p.solimp[0], p.solimp[1], p.solimp[2]
    );
    let n = task.hole.sides;
    let r_in = task.hole_radius();
    let wall = task.hole.wall;
    let depth = task.hole.depth;
    let r_out = r_in + wall;
    // Each box as wide as the polygon's outer edge, so neighbours overlap and leave no gap.
    let half_width = r_out * (std::f64::consts::PI / n as f64).tan();
    let [hx, hy, hz] = hole;
    let mut xml = String::new();
    for i in 0..n {
        let theta = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
        let rc = r_in + 0.5 * wall;
        let group = if theta.sin() < -1e-9 {
            CUTAWAY_GROUP
        } else {
            0
        };
        xml += &format!(
            "  <geom name=\"{HOLE_GEOM_PREFIX}wall{i}\" type=\"box\" size=\"{} {half_width} {}\" pos=\"{} {} {}\" euler=\"0 0 {theta}\" {contact} rgba=\"{HOLE_RGBA}\" group=\"{group}\"/>\n",
            0.5 * wall,
            0.5 * depth,
            hx + rc * theta.cos(),
            hy + rc * theta.sin(),
            hz - 0.5 * depth,
        );
    }
    let floor = 0.01;
    xml += &format!(
        "  <geom name=\"{HOLE_GEOM_PREFIX}floor\" type=\"box\" size=\"{r_out} {r_out} {}\" pos=\"{hx} {hy} {}\" {contact} rgba=\"{HOLE_RGBA}\"/>\n",
        0.5 * floor,
        hz - depth - 0.5 * floor,
    );
    // Top plates: a square frame whose inner edge lies inside the wall ring.
    let inner = r_in + 0.5 * wall;
    let outer = 0.1;
    let half_len = 0.5 * (outer - inner);
    let mid = inner + half_len;
    let zc = hz - 0.5 * depth;
    for (k, (dx, dy, sx, sy)) in [
        (mid, 0.0, half_len, outer),
        (-mid, 0.0, half_len, outer),
        (0.0, mid, inner, half_len),
        (0.0, -mid, inner, half_len),
    ]
    .into_iter()
    .enumerate()
    {
        let group = if dy < 0.0 { CUTAWAY_GROUP } else { 0 };
        xml += &format!(
            "  <geom name=\"{HOLE_GEOM_PREFIX}plate{k}\" type=\"box\" size=\"{sx} {sy} {}\" pos=\"{} {} {zc}\" {contact} rgba=\"{HOLE_RGBA}\" group=\"{group}\"/>\n",
            0.5 * depth,
            hx + dx,
            hy + dy,
        );
    }
    // A key light from above and in front of the arm (no shadow: shadows tripled the time of
    // a frame in Mesa's software rasterizer).
    xml += &format!(
        "  <light name=\"key\" pos=\"{} {} {}\" dir=\"-0.3 0.5 -1\" diffuse=\"0.6 0.6 0.6\" castshadow=\"false\"/>\n",
        hx + 0.3,
        hy - 0.5,
        hz + 1.0
    );
    let table_top = hz - depth - floor;
    xml += &format!(
        "  <geom name=\"table\" type=\"box\" size=\"0.15 0.15 0.02\" pos=\"{hx} {hy} {}\" {contact} rgba=\"{TABLE_RGBA}\"/>\n",
        table_top - 0.02
    );
    xml
}

/// The full MJCF of `profile`'s arm in the task scene.
pub fn compose(robot_xml: &str, profile: &RobotProfile, task: &TaskConfig) -> Result<String> {
    let err = |m: String| model_error(profile, m);
    // Checked first: a cut-off file would otherwise be reported by whatever the search
    // below misses first (e.g. the flange site), which misleads.
    if !robot_xml.trim_end().ends_with("</mujoco>") {
        return Err(err(
            "truncated or not MJCF: the file does not end with </mujoco>".into(),
        ));
    }
    let mut xml = robot_xml.to_string();

    // 1. The peg, right after the flange site (which sits at its body's origin).
    let name_attr = format!("name=\"{}\"", profile.flange_site);
    let sites: Vec<usize> = xml
        .match_indices("<site")
        .map(|(i, _)| i)
        .filter(|&i| {
            let open_end = xml[i..].find('>').map_or(xml.len(), |e| i + e);
            xml[i..open_end].contains(&name_attr)
        })
        .collect();
    let elem_start = match sites.as_slice() {
        [one] => *one,
        [] => {
            return Err(err(format!(
                "no <site {name_attr}> (the profile's flange_site)"
            )));
        }
        _ => return Err(err(format!("<site {name_attr}> appears more than once"))),
    };
    let site_end = element_end(&xml, elem_start, "site")
        .ok_or_else(|| err("unterminated flange <site>".into()))?;
    xml.insert_str(site_end, &peg_xml(task));

    // 2. The mount frame around the arm, and the scene, inside <worldbody>.
    let wb = find_unique(&xml, "<worldbody>").map_err(|m| err(format!("worldbody: {m}")))?;
    let wb_open_end = wb + "<worldbody>".len();
    let m = profile.mount_pos;
    xml.insert_str(
        wb_open_end,
        &format!(
            "\n<frame pos=\"{}\" euler=\"0 0 {}\">",
            fmt3(m),
            profile.mount_yaw
        ),
    );
    let wb_close = find_unique(&xml, "</worldbody>").map_err(|m| err(format!("worldbody: {m}")))?;
    let hole = hole_in_world(profile, task);
    xml.insert_str(wb_close, &format!("</frame>\n{}", scene_xml(task, hole)));

    // 3. Options and sensors, before </mujoco>.
    let end = xml
        .rfind("</mujoco>")
        .ok_or_else(|| err("no closing </mujoco>".into()))?;
    let options = format!(
        r#"
<visual>
  <global offwidth="{offwidth}" offheight="{offheight}"/>
  <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
  <quality shadowsize="2048"/>
</visual>
<asset>
  <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.85" rgb2="0.1 0.12 0.16" width="64" height="384"/>
</asset>
<option timestep="{ts}" integrator="implicitfast" cone="elliptic" impratio="{imp}">
  <flag {COLLISION_FLAGS}/>
</option>
<sensor>
  <force name="{FT_FORCE_SENSOR}" site="{FT_SITE}"/>
  <torque name="{FT_TORQUE_SENSOR}" site="{FT_SITE}"/>
</sensor>
"#,
        ts = task.physics.timestep(),
        imp = task.physics.impratio,
        offwidth = render::MAX_WIDTH,
        offheight = render::MAX_HEIGHT,
    );
    xml.insert_str(end, &options);
    Ok(xml)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn element_end_handles_self_closing_and_paired_tags() {
        let xml = r#"<a><site name="s"/><site name="t">x</site></a>"#;
        let s = xml.find("<site").unwrap();
        assert_eq!(
            &xml[s..element_end(xml, s, "site").unwrap()],
            r#"<site name="s"/>"#
        );
        let t = xml.rfind("<site").unwrap();
        assert_eq!(
            &xml[t..element_end(xml, t, "site").unwrap()],
            r#"<site name="t">x</site>"#
        );
    }

    #[test]
    fn find_unique_rejects_missing_and_repeated() {
        assert!(find_unique("abc", "x").is_err());
        assert!(find_unique("xax", "x").is_err());
        assert_eq!(find_unique("abxc", "x"), Ok(2));
    }
}
