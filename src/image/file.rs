//! Image files in and out for the offline tools: one loader for every PNG or JPEG a person hands
//! in (calibration boards, photos, `infer` images), the format taken from the bytes, not the name.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ImageFileError {
    #[error("cannot read image {path}")]
    Read {
        path: PathBuf,
        #[source]
        source: ::image::ImageError,
    },
    #[error("cannot write image {path}")]
    Write {
        path: PathBuf,
        #[source]
        source: ::image::ImageError,
    },
}

/// A PNG or JPEG file, decoded.
pub fn load(path: &Path) -> Result<::image::DynamicImage, ImageFileError> {
    let read = |source| ImageFileError::Read {
        path: path.to_owned(),
        source,
    };
    ::image::ImageReader::open(path)
        .map_err(|e| read(::image::ImageError::IoError(e)))?
        .with_guessed_format()
        .map_err(|e| read(::image::ImageError::IoError(e)))?
        .decode()
        .map_err(read)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error as _;

    #[test]
    fn a_missing_file_names_itself_and_keeps_the_cause() {
        let err = load(Path::new("no/such/image.png")).unwrap_err();
        assert_eq!(err.to_string(), "cannot read image no/such/image.png");
        assert!(err.source().is_some());
    }
}
