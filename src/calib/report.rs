//! The text the CLI prints for a solve's result.

use super::mono::MonoCalibration;
use super::quality::ParamEstimate;
use super::stereo::StereoCalibration;
use std::fmt;

fn write_params(f: &mut fmt::Formatter<'_>, params: &[ParamEstimate]) -> fmt::Result {
    for p in params {
        match (p.fixed, p.std_dev) {
            (true, _) => writeln!(f, "  {:<5} {:>12.6}  (fixed)", p.name, p.value)?,
            (false, Some(s)) => writeln!(f, "  {:<5} {:>12.6}  ± {:.6}", p.name, p.value, s)?,
            (false, None) => writeln!(f, "  {:<5} {:>12.6}  ± undetermined", p.name, p.value)?,
        }
    }
    Ok(())
}

impl fmt::Display for MonoCalibration {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} camera: RMS {:.3} px over {} views ({} dropped), {} iterations",
            self.camera.model_name(),
            self.rms_px,
            self.views.len(),
            self.dropped.len(),
            self.iterations
        )?;
        write_params(f, &self.params)?;
        for v in &self.views {
            writeln!(f, "  view {:>3}  RMS {:.3} px", v.index, v.rms_px)?;
        }
        for w in &self.warnings {
            writeln!(f, "  warning: {w}")?;
        }
        Ok(())
    }
}

impl fmt::Display for StereoCalibration {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "stereo: baseline {:.2} mm, rotation {:.3}°, RMS left {:.3} px, right {:.3} px over {} pairs ({} dropped), {} iterations",
            self.baseline_mm(),
            self.rotation_deg(),
            self.rms_left_px,
            self.rms_right_px,
            self.views.len(),
            self.dropped.len(),
            self.iterations
        )?;
        let t = self.right_from_left.translation.vector;
        writeln!(
            f,
            "  right_from_left t = ({:.3}, {:.3}, {:.3}) mm ± ({:.3}, {:.3}, {:.3}); rotation ± {:.4}°",
            t.x,
            t.y,
            t.z,
            self.translation_std_mm[0],
            self.translation_std_mm[1],
            self.translation_std_mm[2],
            self.rotation_std_deg
        )?;
        writeln!(f, "left {}:", self.left.model_name())?;
        write_params(f, &self.left_params)?;
        writeln!(f, "right {}:", self.right.model_name())?;
        write_params(f, &self.right_params)?;
        for v in &self.views {
            writeln!(
                f,
                "  pair {:>3}  RMS left {:.3} px, right {:.3} px",
                v.index, v.rms_left_px, v.rms_right_px
            )?;
        }
        for w in &self.warnings {
            writeln!(f, "  warning: {w}")?;
        }
        Ok(())
    }
}
