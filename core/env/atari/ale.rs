//! A safe owner of one ALE 0.6 emulator (`ale-sys`), and nothing more.
//!
//! ALE calls `exit(1)` on a ROM file name it does not know and on a file it cannot read, so
//! nothing reaches [`Emulator::load`] that [`super::roms::RomDir`] has not checked.

use std::ffi::CString;
use std::path::Path;
use std::sync::Mutex;

/// The raw screen: 160 x 210 pixels.
pub const SCREEN_WIDTH: usize = 160;
/// Rows of the raw screen.
pub const SCREEN_HEIGHT: usize = 210;
/// Bytes of the console's RAM.
pub const RAM_SIZE: usize = 128;

/// One ALE interface with a loaded ROM.
pub struct Emulator {
    raw: *mut ale_sys::ALEInterface,
    actions: Vec<i32>,
}

// One emulator is used by one thread at a time. ALE's global state is its logger level and
// what a load writes: Cartridge::myAboutString, a static std::string that every ROM load
// assigns (two at once can corrupt the heap), and M6502's static BCD table, which every
// load rewrites with the same values. Loads take `LOADS`; freeing and stepping write no
// shared state.
unsafe impl Send for Emulator {}

static LOADS: Mutex<()> = Mutex::new(());

/// ALE's `random_seed` for `seed`: never 0, which ALE reads as "seed from the clock".
fn ale_seed(seed: u64) -> i32 {
    match (seed % i32::MAX as u64) as i32 {
        0 => i32::MAX,
        s => s,
    }
}

impl Emulator {
    /// Loads `rom` with ALE's pseudo-random generator seeded by `seed` and ALE's own sticky
    /// actions off (the environment draws them, see `environment::Sticky`). The caller has
    /// checked the file.
    pub fn load(rom: &Path, seed: u64) -> anyhow::Result<Self> {
        let path = rom
            .to_str()
            .and_then(|s| CString::new(s).ok())
            .ok_or_else(|| anyhow::anyhow!("ROM path {} is not valid UTF-8", rom.display()))?;
        let _load = LOADS
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        // SAFETY: the logger level is a global int; the interface is freed in Drop.
        let raw = unsafe {
            ale_sys::setLoggerMode(2); // errors only: no banner on every load
            ale_sys::ALE_new()
        };
        anyhow::ensure!(!raw.is_null(), "ALE could not create an emulator");
        let mut emulator = Self {
            raw,
            actions: Vec::new(),
        };
        emulator.set_int("random_seed", ale_seed(seed));
        emulator.set_float("repeat_action_probability", 0.0);
        emulator.set_int("frame_skip", 1);
        // SAFETY: `path` is a NUL-terminated string that outlives the call.
        unsafe { ale_sys::loadROM(emulator.raw, path.as_ptr()) };
        emulator.actions = emulator.minimal_actions();
        Ok(emulator)
    }

    fn set_int(&mut self, key: &str, value: i32) {
        let key = CString::new(key).expect("keys are literals");
        // SAFETY: both pointers are valid for the call.
        unsafe { ale_sys::setInt(self.raw, key.as_ptr(), value) };
    }

    fn set_float(&mut self, key: &str, value: f32) {
        let key = CString::new(key).expect("keys are literals");
        // SAFETY: both pointers are valid for the call.
        unsafe { ale_sys::setFloat(self.raw, key.as_ptr(), value) };
    }

    fn minimal_actions(&self) -> Vec<i32> {
        // SAFETY: the buffer holds exactly the size ALE reports.
        unsafe {
            let n = ale_sys::getMinimalActionSize(self.raw).max(0) as usize;
            let mut actions = vec![0i32; n];
            ale_sys::getMinimalActionSet(self.raw, actions.as_mut_ptr());
            actions
        }
    }

    /// The game's minimal action set, as ALE action numbers.
    pub fn actions(&self) -> &[i32] {
        &self.actions
    }

    /// One emulator frame with ALE action `action`; the reward it earned.
    pub fn act(&mut self, action: i32) -> i32 {
        // SAFETY: the interface is live; ALE ignores actions it does not know.
        unsafe { ale_sys::act(self.raw, action) }
    }

    /// Starts the game over (ALE's own reset, no-ops and all).
    pub fn reset(&mut self) {
        // SAFETY: the interface is live.
        unsafe { ale_sys::reset_game(self.raw) }
    }

    /// The game has ended.
    pub fn game_over(&self) -> bool {
        // SAFETY: the interface is live.
        unsafe { ale_sys::game_over(self.raw) }
    }

    /// Lives left, as the game's RAM reports them.
    pub fn lives(&self) -> i32 {
        // SAFETY: the interface is live.
        unsafe { ale_sys::lives(self.raw) }
    }

    /// The screen as ALE's luminance, `SCREEN_HEIGHT x SCREEN_WIDTH` bytes.
    pub fn grayscale(&self, out: &mut [u8]) {
        assert_eq!(out.len(), SCREEN_WIDTH * SCREEN_HEIGHT);
        // SAFETY: `out` holds one byte per pixel of the 160 x 210 screen.
        unsafe { ale_sys::getScreenGrayscale(self.raw, out.as_mut_ptr()) }
    }

    /// The console's 128 bytes of RAM.
    pub fn ram(&self) -> [u8; RAM_SIZE] {
        let mut ram = [0u8; RAM_SIZE];
        // SAFETY: the Atari 2600 has exactly 128 bytes of RAM.
        unsafe { ale_sys::getRAM(self.raw, ram.as_mut_ptr()) };
        ram
    }

    /// The emulator's state with its pseudo-random generator, serialised (ALE leaves out
    /// the previous action that its sticky actions repeat).
    pub fn save(&self) -> Vec<u8> {
        // SAFETY: the state is freed here after it is copied out.
        unsafe {
            let state = ale_sys::cloneSystemState(self.raw);
            let len = ale_sys::encodeStateLen(state).max(0) as usize;
            let mut bytes = vec![0u8; len];
            ale_sys::encodeState(state, bytes.as_mut_ptr().cast(), len as i32);
            ale_sys::deleteState(state);
            bytes
        }
    }

    /// Returns to a state from [`Emulator::save`] of the same game.
    pub fn restore(&mut self, bytes: &[u8]) {
        // SAFETY: ALE copies the bytes into a new state, which is freed after loading.
        unsafe {
            let state = ale_sys::decodeState(bytes.as_ptr().cast(), bytes.len() as i32);
            ale_sys::restoreSystemState(self.raw, state);
            ale_sys::deleteState(state);
        }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        // SAFETY: `raw` came from ALE_new and is freed once.
        unsafe { ale_sys::ALE_del(self.raw) }
    }
}

#[cfg(test)]
mod tests {
    use super::ale_seed;

    #[test]
    fn no_seed_asks_ale_for_the_clock() {
        for seed in [0, i32::MAX as u64, 2 * i32::MAX as u64, u64::MAX] {
            assert_ne!(ale_seed(seed), 0, "{seed}");
        }
        assert_eq!(ale_seed(7), 7);
        assert_ne!(ale_seed(0), ale_seed(1));
    }
}
