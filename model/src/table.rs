//! The table the robot stands at: the Panda's base at the origin of the
//! base frame, the table top at z = 0 in front of it.

/// Usable table-top rectangle in the base frame, metres: objects and
/// containers must stand fully inside it.
pub const X_RANGE: (f64, f64) = (0.20, 0.80);
pub const Y_RANGE: (f64, f64) = (-0.60, 0.60);

/// Whether a footprint of radius `r` centred at `(x, y)` is on the table.
pub fn holds_circle(x: f64, y: f64, r: f64) -> bool {
    x - r >= X_RANGE.0 && x + r <= X_RANGE.1 && y - r >= Y_RANGE.0 && y + r <= Y_RANGE.1
}

/// Whether a rectangle of `size` centred at `(x, y)` is on the table.
pub fn holds_rect(x: f64, y: f64, size: [f64; 2]) -> bool {
    x - size[0] / 2.0 >= X_RANGE.0
        && x + size[0] / 2.0 <= X_RANGE.1
        && y - size[1] / 2.0 >= Y_RANGE.0
        && y + size[1] / 2.0 <= Y_RANGE.1
}
