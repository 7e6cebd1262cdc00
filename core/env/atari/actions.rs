//! ALE's action numbers that the scripted players press.

pub(super) const NOOP: i32 = 0;
pub(super) const FIRE: i32 = 1;
pub(super) const RIGHT: i32 = 3;
pub(super) const LEFT: i32 = 4;
pub(super) const UPFIRE: i32 = 10;
pub(super) const RIGHTFIRE: i32 = 11;
pub(super) const LEFTFIRE: i32 = 12;
pub(super) const DOWNFIRE: i32 = 13;
pub(super) const UPRIGHTFIRE: i32 = 14;
pub(super) const UPLEFTFIRE: i32 = 15;
pub(super) const DOWNRIGHTFIRE: i32 = 16;
pub(super) const DOWNLEFTFIRE: i32 = 17;
