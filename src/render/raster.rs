//! 8-bit RGB images and their files: binary PPM (P6), written and read by gnrad itself,
//! and PNG, encoded and decoded by the `png` crate. The format follows the output name's
//! extension.

use std::io::Write;

/// An 8-bit sRGB image, rows top to bottom, `pixels.len() == width * height`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[u8; 3]>,
}

impl Image {
    pub fn black(width: u32, height: u32) -> Image {
        Image { width, height, pixels: vec![[0; 3]; width as usize * height as usize] }
    }

    /// The pixel at column `x`, row `y` (0 the top). Panics outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        assert!(x < self.width && y < self.height, "pixel ({x}, {y}) outside a {}x{} image", self.width, self.height);
        self.pixels[y as usize * self.width as usize + x as usize]
    }

    /// The pixels as interleaved RGB bytes, after checking their count.
    fn raster(&self) -> Result<Vec<u8>, ImageError> {
        let expected = self.width as usize * self.height as usize;
        if self.pixels.len() != expected {
            return Err(ImageError::BadPixelCount { width: self.width, height: self.height, got: self.pixels.len() });
        }
        Ok(self.pixels.iter().flatten().copied().collect())
    }
}

/// An image file format, chosen by a name's extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Png,
    Ppm,
}

impl Format {
    /// `.png` or `.ppm` (in any letter case); anything else is an error.
    pub fn from_name(name: &str) -> Result<Format, ImageError> {
        let ext = std::path::Path::new(name).extension().and_then(|e| e.to_str()).unwrap_or("");
        if ext.eq_ignore_ascii_case("png") {
            Ok(Format::Png)
        } else if ext.eq_ignore_ascii_case("ppm") {
            Ok(Format::Ppm)
        } else {
            Err(ImageError::UnknownFormat(name.to_string()))
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    #[error("`{0}` does not name an image type: end it in .png or .ppm")]
    UnknownFormat(String),
    #[error("the image has {got} pixels, not {width} x {height}")]
    BadPixelCount { width: u32, height: u32, got: usize },
    #[error("PNG encoding failed: {0}")]
    Png(#[from] png::EncodingError),
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

/// Why bytes are not a binary PPM image.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PpmError {
    #[error("not a binary PPM image (it does not start with `P6`)")]
    BadMagic,
    #[error("the PPM data ends in or before its {0}")]
    Truncated(&'static str),
    #[error("the PPM {0} is not a decimal number")]
    BadNumber(&'static str),
    #[error("the PPM {0} is out of range")]
    OutOfRange(&'static str),
    #[error("the PPM raster has {got} bytes, fewer than the {expected} the header promises")]
    ShortRaster { expected: usize, got: usize },
    #[error("a PPM sample exceeds the maxval {0}")]
    SampleOverMax(u16),
}

/// Writes a binary PPM (P6, maxval 255).
pub fn write_ppm(image: &Image, mut out: impl Write) -> Result<(), ImageError> {
    let raster = image.raster()?;
    write!(out, "P6\n{} {}\n255\n", image.width, image.height)?;
    out.write_all(&raster)?;
    out.flush()?;
    Ok(())
}

/// Encodes a PNG (8-bit RGB): fast deflate, each row's filter chosen adaptively.
pub fn encode_png(image: &Image) -> Result<Vec<u8>, ImageError> {
    encode_png_with(image, png::Compression::Fast, png::Filter::Adaptive)
}

/// Encodes a PNG (8-bit RGB) favouring speed: fast deflate and the `Up` filter for every
/// row, faster than [`encode_png`] for somewhat larger files (`cargo bench --bench gems -- frames`
/// prints both times). For intermediate frames, which are encoded while the solve runs.
pub fn encode_png_fast(image: &Image) -> Result<Vec<u8>, ImageError> {
    encode_png_with(image, png::Compression::Fast, png::Filter::Up)
}

fn encode_png_with(image: &Image, compression: png::Compression, filter: png::Filter) -> Result<Vec<u8>, ImageError> {
    let raster = image.raster()?;
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, image.width, image.height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(compression);
    encoder.set_filter(filter);
    encoder.write_header()?.write_image_data(&raster)?;
    Ok(out)
}

/// Decodes an 8-bit RGB PNG, the kind [`encode_png`] writes; other PNG kinds are refused.
pub fn decode_png(bytes: &[u8]) -> Result<Image, String> {
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().map_err(|e| e.to_string())?;
    let (color, depth) = reader.output_color_type();
    if (color, depth) != (png::ColorType::Rgb, png::BitDepth::Eight) {
        return Err(format!("a {color:?} PNG of depth {depth:?}, not 8-bit RGB"));
    }
    let size = reader.output_buffer_size().ok_or("the PNG is too large")?;
    let mut raster = vec![0; size];
    let frame = reader.next_frame(&mut raster).map_err(|e| e.to_string())?;
    raster.truncate(frame.buffer_size());
    let pixels = raster.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
    Ok(Image { width: frame.width, height: frame.height, pixels })
}

/// Writes an intermediate frame in `format` (a PNG with [`encode_png_fast`]).
pub fn write_frame(image: &Image, format: Format, mut out: impl Write) -> Result<(), ImageError> {
    match format {
        Format::Ppm => write_ppm(image, out),
        Format::Png => {
            out.write_all(&encode_png_fast(image)?)?;
            out.flush()?;
            Ok(())
        }
    }
}

/// Reads the first image of a binary PPM (P6) file, per the netpbm specification:
/// whitespace is blank, tab, CR, LF, VT or FF; a `#` up to and including the next CR or
/// LF is a comment wherever it appears before the raster (even inside a number);
/// exactly one whitespace byte follows the maxval. Maxvals other than 255 are rescaled to
/// 8 bits; bytes after the first image are ignored (netpbm allows a stream of images).
/// Never allocates more than the input's size for the raster.
pub fn read_ppm(bytes: &[u8]) -> Result<Image, PpmError> {
    if bytes.len() < 2 || &bytes[..2] != b"P6" {
        return Err(PpmError::BadMagic);
    }
    let mut header = Header { bytes, pos: 2 };
    let width = header.number("width")?;
    let height = header.number("height")?;
    let maxval = header.number("maxval")?;
    if width == 0 || width > u64::from(u32::MAX) {
        return Err(PpmError::OutOfRange("width"));
    }
    if height == 0 || height > u64::from(u32::MAX) {
        return Err(PpmError::OutOfRange("height"));
    }
    if maxval == 0 || maxval > 65_535 {
        return Err(PpmError::OutOfRange("maxval"));
    }
    let maxval = maxval as u16;
    let sample_bytes = if maxval < 256 { 1 } else { 2 };
    let raster = &bytes[header.pos..];
    let expected = width
        .checked_mul(height)
        .and_then(|n| n.checked_mul(3 * sample_bytes))
        .and_then(|n| usize::try_from(n).ok())
        .ok_or(PpmError::OutOfRange("image size"))?;
    if raster.len() < expected {
        return Err(PpmError::ShortRaster { expected, got: raster.len() });
    }
    let sample = |k: usize| -> Result<u8, PpmError> {
        let v = if sample_bytes == 1 {
            u32::from(raster[k])
        } else {
            u32::from(raster[2 * k]) << 8 | u32::from(raster[2 * k + 1])
        };
        if v > u32::from(maxval) {
            return Err(PpmError::SampleOverMax(maxval));
        }
        let m = u32::from(maxval);
        Ok(((v * 255 + m / 2) / m) as u8)
    };
    let count = expected / (3 * sample_bytes as usize);
    let mut pixels = Vec::with_capacity(count);
    for p in 0..count {
        pixels.push([sample(3 * p)?, sample(3 * p + 1)?, sample(3 * p + 2)?]);
    }
    Ok(Image { width: width as u32, height: height as u32, pixels })
}

/// The PPM header after the magic number.
struct Header<'a> {
    bytes: &'a [u8],
    pos: usize,
}

fn is_whitespace(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\r' | b'\n' | 0x0b | 0x0c)
}

impl Header<'_> {
    /// The next header byte with comments removed, consuming it.
    fn next(&mut self) -> Option<u8> {
        loop {
            let b = *self.bytes.get(self.pos)?;
            self.pos += 1;
            if b != b'#' {
                return Some(b);
            }
            while let Some(&c) = self.bytes.get(self.pos) {
                self.pos += 1;
                if c == b'\n' || c == b'\r' {
                    break;
                }
            }
        }
    }

    /// Skips whitespace, reads a decimal number and consumes the single whitespace byte
    /// that ends it.
    fn number(&mut self, what: &'static str) -> Result<u64, PpmError> {
        let mut b = loop {
            match self.next() {
                None => return Err(PpmError::Truncated(what)),
                Some(b) if is_whitespace(b) => {}
                Some(b) => break b,
            }
        };
        if !b.is_ascii_digit() {
            return Err(PpmError::BadNumber(what));
        }
        let mut value: u64 = 0;
        loop {
            value = value
                .checked_mul(10)
                .and_then(|v| v.checked_add(u64::from(b - b'0')))
                .filter(|v| *v <= u64::from(u32::MAX))
                .ok_or(PpmError::OutOfRange(what))?;
            match self.next() {
                Some(c) if c.is_ascii_digit() => b = c,
                Some(c) if is_whitespace(c) => return Ok(value),
                Some(_) => return Err(PpmError::BadNumber(what)),
                None => return Err(PpmError::Truncated(what)),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_image() -> Image {
        let (width, height) = (5, 3);
        let pixels = (0..width * height).map(|k| [k as u8, (17 * k) as u8, 255 - k as u8]).collect();
        Image { width, height, pixels }
    }

    #[test]
    fn ppm_round_trip() {
        let img = sample_image();
        let mut bytes = Vec::new();
        write_ppm(&img, &mut bytes).unwrap();
        assert!(bytes.starts_with(b"P6\n5 3\n255\n"));
        assert_eq!(bytes.len(), 11 + 45);
        assert_eq!(read_ppm(&bytes).unwrap(), img);
    }

    #[test]
    fn header_comments_and_whitespace() {
        let raster = [1u8, 2, 3, 4, 5, 6];
        let mut bytes =
            b"P6 # made by hand\r\n\t2\x0b#w\n1 # a comment ends the line\n2#inside a number\n55\x0c".to_vec();
        bytes.extend_from_slice(&raster);
        bytes.extend_from_slice(b"trailing bytes: the next image of a stream");
        let img = read_ppm(&bytes).unwrap();
        assert_eq!((img.width, img.height), (2, 1));
        assert_eq!(img.pixels, vec![[1, 2, 3], [4, 5, 6]]);
        // A comment after the maxval: its newline does not end the header; the next does.
        let mut bytes = b"P6 1 1 255#c\n\n".to_vec();
        bytes.extend_from_slice(&[9, 8, 7]);
        assert_eq!(read_ppm(&bytes).unwrap().pixels, vec![[9, 8, 7]]);
    }

    #[test]
    fn other_maxvals_are_rescaled() {
        let mut bytes = b"P6 2 1 15\n".to_vec();
        bytes.extend_from_slice(&[0, 15, 7, 15, 15, 8]);
        assert_eq!(read_ppm(&bytes).unwrap().pixels, vec![[0, 255, 119], [255, 255, 136]]);
        let mut bytes = b"P6 1 1 65535\n".to_vec();
        bytes.extend_from_slice(&[0xff, 0xff, 0, 0, 0x80, 0x00]);
        assert_eq!(read_ppm(&bytes).unwrap().pixels, vec![[255, 0, 128]]);
    }

    #[test]
    fn malformed_input_is_an_error() {
        let cases: &[(&[u8], PpmError)] = &[
            (b"", PpmError::BadMagic),
            (b"P3 1 1 255\n", PpmError::BadMagic),
            (b"P6", PpmError::Truncated("width")),
            (b"P6 1", PpmError::Truncated("width")),
            (b"P6 1 1", PpmError::Truncated("height")),
            (b"P6 1 1 255", PpmError::Truncated("maxval")),
            (b"P6 x 1 255\n", PpmError::BadNumber("width")),
            (b"P6 1x 1 255\n", PpmError::BadNumber("width")),
            (b"P6 -1 1 255\n", PpmError::BadNumber("width")),
            (b"P6 0 1 255\n", PpmError::OutOfRange("width")),
            (b"P6 1 0 255\n", PpmError::OutOfRange("height")),
            (b"P6 1 1 0\n", PpmError::OutOfRange("maxval")),
            (b"P6 1 1 65536\n", PpmError::OutOfRange("maxval")),
            (b"P6 99999999999 1 255\n", PpmError::OutOfRange("width")),
            (b"P6 1 1 255\n\x01\x02", PpmError::ShortRaster { expected: 3, got: 2 }),
            (b"P6 4294967295 4294967295 255\n", PpmError::OutOfRange("image size")),
            (b"P6 1 1 15\n\x01\x02\x10", PpmError::SampleOverMax(15)),
        ];
        for (bytes, expected) in cases {
            assert_eq!(read_ppm(bytes).err().as_ref(), Some(expected), "{:?}", String::from_utf8_lossy(bytes));
        }
    }

    #[test]
    fn formats_by_extension() {
        assert_eq!(Format::from_name("a.png").unwrap(), Format::Png);
        assert_eq!(Format::from_name("dir/a.b.PPM").unwrap(), Format::Ppm);
        for bad in ["a", "a.jpg", "png", "a.png.txt", ""] {
            assert!(matches!(Format::from_name(bad), Err(ImageError::UnknownFormat(_))), "{bad}");
        }
    }

    #[test]
    fn inconsistent_images_are_refused() {
        let img = Image { width: 2, height: 2, pixels: vec![[0; 3]; 3] };
        assert!(matches!(write_ppm(&img, Vec::new()), Err(ImageError::BadPixelCount { .. })));
        assert!(matches!(encode_png(&img), Err(ImageError::BadPixelCount { .. })));
    }
}
