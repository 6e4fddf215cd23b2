//! A built-in 5×7 bitmap font for the digits 0–9, drawn on the display's target squares. Own
//! design; one cell of ink per stroke so digits stay legible down to ~2 px per cell.

/// Glyph rows top to bottom; bit 4 is the leftmost column.
const GLYPHS: [[u8; 7]; 10] = [
    [0b01110, 0b10001, 0b10011, 0b10101, 0b11001, 0b10001, 0b01110], // 0
    [0b00100, 0b01100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110], // 1
    [0b01110, 0b10001, 0b00001, 0b00010, 0b00100, 0b01000, 0b11111], // 2
    [0b11111, 0b00010, 0b00100, 0b00010, 0b00001, 0b10001, 0b01110], // 3
    [0b00010, 0b00110, 0b01010, 0b10010, 0b11111, 0b00010, 0b00010], // 4
    [0b11111, 0b10000, 0b11110, 0b00001, 0b00001, 0b10001, 0b01110], // 5
    [0b00110, 0b01000, 0b10000, 0b11110, 0b10001, 0b10001, 0b01110], // 6
    [0b11111, 0b00001, 0b00010, 0b00100, 0b01000, 0b01000, 0b01000], // 7
    [0b01110, 0b10001, 0b10001, 0b01110, 0b10001, 0b10001, 0b01110], // 8
    [0b01110, 0b10001, 0b10001, 0b01111, 0b00001, 0b00010, 0b01100], // 9
];

pub const GLYPH_COLS: u32 = 5;
pub const GLYPH_ROWS: u32 = 7;
/// Blank columns between two digits.
pub const SPACING_COLS: u32 = 1;

/// Whether cell (col, row) of a digit's glyph is ink; false outside the glyph or for non-digits.
pub fn glyph_ink(digit: u8, col: u32, row: u32) -> bool {
    if digit > 9 || col >= GLYPH_COLS || row >= GLYPH_ROWS {
        return false;
    }
    GLYPHS[digit as usize][row as usize] & (1 << (GLYPH_COLS - 1 - col)) != 0
}

/// The decimal digits of a number, most significant first (at most 3: numbers are u8).
pub fn digits(number: u8) -> impl Iterator<Item = u8> {
    let (h, t, o) = (number / 100, number / 10 % 10, number % 10);
    let skip = if h > 0 {
        0
    } else if t > 0 {
        1
    } else {
        2
    };
    [h, t, o].into_iter().skip(skip)
}

/// Width of a number's text in cells.
pub fn text_cols(number: u8) -> u32 {
    let n = digits(number).count() as u32;
    n * GLYPH_COLS + (n - 1) * SPACING_COLS
}

/// Whether cell (col, row) of a number's text (digits left to right, one blank column between)
/// is ink.
pub fn text_ink(number: u8, col: u32, row: u32) -> bool {
    let pitch = GLYPH_COLS + SPACING_COLS;
    let Some(digit) = digits(number).nth((col / pitch) as usize) else {
        return false;
    };
    glyph_ink(digit, col % pitch, row)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bitmap(digit: u8) -> Vec<bool> {
        (0..GLYPH_ROWS)
            .flat_map(|r| (0..GLYPH_COLS).map(move |c| glyph_ink(digit, c, r)))
            .collect()
    }

    #[test]
    fn every_digit_has_a_distinct_glyph_far_from_the_others() {
        for a in 0..10 {
            for b in (a + 1)..10 {
                let differing = bitmap(a).iter().zip(bitmap(b)).filter(|(x, y)| **x != *y).count();
                assert!(differing >= 3, "{a} and {b} differ in only {differing} cells");
            }
        }
    }

    #[test]
    fn glyph_cells_are_where_drawn() {
        // "1": the stem in the middle column, the base three wide, nothing in the corners.
        assert!((0..7).all(|r| glyph_ink(1, 2, r)));
        assert!(glyph_ink(1, 1, 6) && glyph_ink(1, 3, 6) && !glyph_ink(1, 0, 6));
        // "7": full top bar.
        assert!((0..5).all(|c| glyph_ink(7, c, 0)));
        assert!(!glyph_ink(0, 5, 0) && !glyph_ink(0, 0, 7) && !glyph_ink(10, 2, 2));
    }

    #[test]
    fn text_lays_digits_out_left_to_right() {
        assert_eq!(digits(20).collect::<Vec<_>>(), vec![2, 0]);
        assert_eq!(digits(7).collect::<Vec<_>>(), vec![7]);
        assert_eq!(digits(0).collect::<Vec<_>>(), vec![0]);
        assert_eq!(digits(105).collect::<Vec<_>>(), vec![1, 0, 5]);
        assert_eq!(text_cols(7), 5);
        assert_eq!(text_cols(17), 11);
        for r in 0..7 {
            for c in 0..5 {
                assert_eq!(text_ink(17, c, r), glyph_ink(1, c, r));
                assert_eq!(text_ink(17, c + 6, r), glyph_ink(7, c, r));
                assert!(!text_ink(17, 5, r), "the spacing column is blank");
            }
        }
        assert!(!text_ink(17, 11, 0));
    }
}
