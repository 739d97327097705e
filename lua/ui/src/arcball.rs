//! Shoemake's arcball: dragging over the scene rolls a virtual ball under the pointer.
//!
//! The ball fills most of the scene area, centred. A drag that starts inside it turns the
//! scene about an axis in the screen plane (the pointer's path drags the ball's front); a
//! drag outside it slides along the rim, which turns the scene about the view axis. The
//! rotation turns by the angle between the two points on the ball (not twice it, as in
//! Shoemake's quaternion form), so a drag across the ball's whole width turns it 180°.

use grsh_engine::glam::{DQuat, DVec3};
use mlua::{UserData, UserDataMethods, Value};

/// The fraction of the smaller side of the scene the ball's diameter spans.
pub const BALL_FRACTION: f64 = 0.9;

#[derive(Clone, Debug)]
pub struct ArcBall {
    /// The accumulated rotation, in camera space (x right, y up, z towards the viewer).
    rotation: DQuat,
    /// World directions of the camera's right, up and back axes.
    right: DVec3,
    up: DVec3,
    back: DVec3,
}

impl ArcBall {
    /// A ball for a camera looking along `view` with `up` up (both in world space).
    pub fn new(view: DVec3, up: DVec3) -> Option<ArcBall> {
        let back = -view.try_normalize()?;
        let right = up.cross(back).try_normalize()?;
        let up = back.cross(right);
        Some(ArcBall { rotation: DQuat::IDENTITY, right, up, back })
    }

    /// A pixel of a `w` × `h` scene (y down) on the ball, in camera space.
    fn on_ball(x: f64, y: f64, w: f64, h: f64) -> DVec3 {
        let r = 0.5 * BALL_FRACTION * w.min(h).max(1.0);
        let p = DVec3::new((x - 0.5 * w) / r, (0.5 * h - y) / r, 0.0);
        let d2 = p.x * p.x + p.y * p.y;
        if d2 > 1.0 {
            let s = d2.sqrt();
            DVec3::new(p.x / s, p.y / s, 0.0)
        } else {
            DVec3::new(p.x, p.y, (1.0 - d2).sqrt())
        }
    }

    /// Rolls the ball as the pointer moves from (x0, y0) to (x1, y1) over a `w` × `h` scene.
    pub fn drag(&mut self, from: (f64, f64), to: (f64, f64), w: f64, h: f64) {
        let a = Self::on_ball(from.0, from.1, w, h);
        let b = Self::on_ball(to.0, to.1, w, h);
        let axis = a.cross(b);
        if axis.length_squared() < 1e-18 {
            return;
        }
        let angle = a.dot(b).clamp(-1.0, 1.0).acos();
        let turn = DQuat::from_axis_angle(axis.normalize(), angle);
        self.rotation = (turn * self.rotation).normalize();
    }

    /// The rotation as a world-space axis and an angle in degrees.
    pub fn axis_angle(&self) -> (DVec3, f64) {
        let (axis, angle) = self.rotation.to_axis_angle();
        if angle.abs() < 1e-12 || !axis.is_finite() {
            return (DVec3::Y, 0.0);
        }
        (self.right * axis.x + self.up * axis.y + self.back * axis.z, angle.to_degrees())
    }

    pub fn reset(&mut self) {
        self.rotation = DQuat::IDENTITY;
    }
}

impl UserData for ArcBall {
    fn add_methods<M: UserDataMethods<Self>>(m: &mut M) {
        // ball:drag(x0, y0, x1, y1, w, h): pixels over a w × h scene, y down.
        m.add_method_mut("drag", |_, this, (x0, y0, x1, y1, w, h): (f64, f64, f64, f64, f64, f64)| {
            let all = [x0, y0, x1, y1, w, h];
            if all.iter().any(|v| !v.is_finite()) || w <= 0.0 || h <= 0.0 {
                return Err(mlua::Error::runtime(format!(
                    "ball:drag(x0, y0, x1, y1, w, h) needs finite numbers and a positive size, got {all:?}"
                )));
            }
            this.drag((x0, y0), (x1, y1), w, h);
            Ok(())
        });
        // ball:rotation() -> {x, y, z}, degrees: the world axis and angle, for node:rotate.
        m.add_method("rotation", |lua, this, ()| {
            let (axis, deg) = this.axis_angle();
            Ok((lua.create_sequence_from([axis.x, axis.y, axis.z])?, deg))
        });
        m.add_method_mut("reset", |_, this, ()| {
            this.reset();
            Ok(())
        });
    }
}

/// `ui.arcball{view = {x, y, z}, up = {x, y, z}}`: a ball for that camera (default: looking
/// down −z with +y up).
pub fn new_from_lua(spec: Option<mlua::Table>) -> mlua::Result<ArcBall> {
    let triple = |v: Value, default: DVec3, what: &str| -> mlua::Result<DVec3> {
        match v {
            Value::Nil => Ok(default),
            Value::Table(t) => Ok(DVec3::new(t.get(1)?, t.get(2)?, t.get(3)?)),
            _ => Err(mlua::Error::runtime(format!("ui.arcball: `{what}` must be a table {{x, y, z}}"))),
        }
    };
    let (view, up) = match spec {
        Some(t) => (triple(t.get("view")?, DVec3::NEG_Z, "view")?, triple(t.get("up")?, DVec3::Y, "up")?),
        None => (DVec3::NEG_Z, DVec3::Y),
    };
    ArcBall::new(view, up).ok_or_else(|| {
        mlua::Error::runtime("ui.arcball: `view` and `up` must be non-zero and not parallel".to_string())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_horizontal_drag_through_the_centre_turns_about_up() {
        let mut b = ArcBall::new(DVec3::NEG_Z, DVec3::Y).unwrap();
        b.drag((200.0, 200.0), (260.0, 200.0), 400.0, 400.0);
        let (axis, deg) = b.axis_angle();
        assert!((axis - DVec3::Y).length() < 1e-9, "axis {axis}");
        // 60 px of a 180 px radius: asin(1/3).
        assert!((deg - (1.0f64 / 3.0).asin().to_degrees()).abs() < 1e-9, "angle {deg}");
    }

    #[test]
    fn a_drag_along_the_rim_turns_about_the_view_axis() {
        let mut b = ArcBall::new(DVec3::NEG_Z, DVec3::Y).unwrap();
        // From the right edge to the top edge, outside the ball: a quarter turn about +z.
        b.drag((399.0, 200.0), (200.0, 1.0), 400.0, 400.0);
        let (axis, deg) = b.axis_angle();
        assert!((axis - DVec3::Z).length() < 1e-9 && (deg - 90.0).abs() < 1e-6, "{axis} {deg}");
    }

    #[test]
    fn camera_space_axes_map_to_the_world() {
        // Looking along +x with +y up, screen right is up × back = y × (−x) = +z.
        let mut b = ArcBall::new(DVec3::X, DVec3::Y).unwrap();
        b.drag((200.0, 200.0), (200.0, 140.0), 400.0, 400.0);
        let (axis, _) = b.axis_angle();
        // An upward drag from the centre tips the ball's front up: a turn about −right.
        let right = DVec3::Y.cross(-DVec3::X);
        assert!((axis + right).length() < 1e-9, "axis {axis}, right {right}");
    }
}
