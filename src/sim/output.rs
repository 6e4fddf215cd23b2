//! How frames go to disk: one set of output settings shared by every writer (dataset, calib-set,
//! stream), the per-frame seeds, and directory/JSON helpers with errors naming the path.

use super::image::{save, FileFormat, LinearImage, PixelFormat};
pub use super::json::{read_json, write_json};
use super::photometric::Photometric;
use super::scene::Supersampling;
use super::SimError;
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputSettings {
    pub supersampling: Supersampling,
    pub photometric: Photometric,
    pub pixels: PixelFormat,
    pub file: FileFormat,
    pub seed: u64,
}

impl Default for OutputSettings {
    fn default() -> Self {
        Self {
            supersampling: Supersampling::default(),
            photometric: Photometric::default(),
            pixels: PixelFormat::Rgb,
            file: FileFormat::Png,
            seed: 1,
        }
    }
}

impl OutputSettings {
    /// Applies the photometric stages (noise seeded by frame and eye) and writes both images.
    pub fn write_pair(
        &self,
        images: &[LinearImage; 2],
        frame: u64,
        left: &Path,
        right: &Path,
    ) -> Result<(), SimError> {
        for (eye, (img, path)) in images.iter().zip([left, right]).enumerate() {
            let seed = self.seed ^ (frame << 1 | eye as u64).wrapping_mul(0x2545_F491_4F6C_DD1D);
            let out = self.photometric.apply(img, self.pixels, seed)?;
            save(&out, path, self.file)?;
        }
        Ok(())
    }

    /// File names `<stem>_l.<ext>` and `<stem>_r.<ext>`.
    pub fn pair_names(&self, stem: &str) -> (String, String) {
        let ext = self.file.extension();
        (format!("{stem}_l.{ext}"), format!("{stem}_r.{ext}"))
    }
}

pub fn create_dir(path: &Path) -> Result<(), SimError> {
    std::fs::create_dir_all(path).map_err(|source| SimError::Write {
        path: path.to_owned(),
        source,
    })
}
