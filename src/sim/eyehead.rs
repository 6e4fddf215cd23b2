//! How a person shares a gaze shift between eyes and head. Gaze shifts within an eye-only range
//! are made by the eyes alone; beyond it the head carries a growing share and the eyes the rest,
//! never more than [`EYE_MAX_DEG`] from straight ahead in the head. The numbers follow Stahl
//! (1999, Exp Brain Res 126:41, "Amplitude of human head movements associated with horizontal
//! saccades"): an eye-only range of roughly ±10° and a head contribution rising with a slope of
//! about 0.7 beyond it. Vertical shifts use the same rule, an assumption (vertical head
//! movements are less studied); it makes a person looking down at a table 40° below the robot
//! lower the head by about 20° and the eyes by about 20°, as people do.

use nalgebra::Vector3;

pub const EYE_ONLY_RANGE_DEG: f64 = 10.0;
pub const HEAD_SLOPE: f64 = 0.7;
pub const EYE_MAX_DEG: f64 = 30.0;

/// The head's part of a gaze shift of `shift` degrees.
pub fn head_share(shift: f64) -> f64 {
    let a = shift.abs();
    let head = (HEAD_SLOPE * (a - EYE_ONLY_RANGE_DEG))
        .max(a - EYE_MAX_DEG)
        .max(0.0);
    head.copysign(shift)
}

/// Yaw and pitch (degrees) of a direction in a frame with vertical `up` and horizontal axes
/// `east`, `north`: pitch up positive.
fn yaw_pitch(v: &Vector3<f64>, up: &Vector3<f64>, east: &Vector3<f64>, north: &Vector3<f64>) -> (f64, f64) {
    let pitch = v.dot(up).clamp(-1.0, 1.0).asin();
    (v.dot(east).atan2(v.dot(north)).to_degrees(), pitch.to_degrees())
}

/// Where the face points when the eyes look along `gaze`, for a person whose rest direction is
/// `neutral` (e.g. towards the robot): yaw and pitch of the shift, each split by [`head_share`].
/// `None` for degenerate inputs (zero vectors, `neutral` along `up`).
pub fn head_facing(neutral: &Vector3<f64>, gaze: &Vector3<f64>, up: &Vector3<f64>) -> Option<Vector3<f64>> {
    let up = up.try_normalize(1e-12)?;
    let (n, g) = (neutral.try_normalize(1e-12)?, gaze.try_normalize(1e-12)?);
    let north = (n - up * n.dot(&up)).try_normalize(1e-9)?;
    let east = north.cross(&up);
    let (ny, np) = yaw_pitch(&n, &up, &east, &north);
    let (gy, gp) = yaw_pitch(&g, &up, &east, &north);
    let dyaw = (gy - ny + 540.0).rem_euclid(360.0) - 180.0;
    let yaw = (ny + head_share(dyaw)).to_radians();
    let pitch = (np + head_share(gp - np)).to_radians();
    Some((north * yaw.cos() + east * yaw.sin()) * pitch.cos() + up * pitch.sin())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_shifts_are_eyes_only_large_ones_mostly_head() {
        assert_eq!(head_share(8.0), 0.0);
        assert_eq!(head_share(-10.0), 0.0);
        assert!((head_share(40.0) - 21.0).abs() < 1e-12);
        assert!((head_share(-40.0) + 21.0).abs() < 1e-12);
        // 80°: the slope would leave the eyes at 31°, beyond their limit: the head takes the rest.
        assert!((head_share(80.0) - 50.0).abs() < 1e-12);
    }

    #[test]
    fn facing_splits_yaw_and_pitch() {
        let up = Vector3::z();
        let neutral = Vector3::x();
        let angle = |a: &Vector3<f64>, b: &Vector3<f64>| a.angle(b).to_degrees();
        // 40° down: the head takes 21°.
        let down = Vector3::new(40f64.to_radians().cos(), 0.0, -40f64.to_radians().sin());
        let f = head_facing(&neutral, &down, &up).unwrap();
        assert!((angle(&f, &neutral) - 21.0).abs() < 1e-9, "{f:?}");
        assert!((angle(&f, &down) - 19.0).abs() < 1e-9);
        // 5° sideways: eyes only.
        let side = Vector3::new(5f64.to_radians().cos(), 5f64.to_radians().sin(), 0.0);
        assert!(angle(&head_facing(&neutral, &side, &up).unwrap(), &neutral) < 1e-9);
        assert!(head_facing(&up, &side, &up).is_none());
    }
}
