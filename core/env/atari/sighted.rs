//! Scripts that read the screen, for Demon Attack, Name This Game and Seaquest: what they
//! do follows from what the frame shows, as the RAM trackers' paddle follows the ball. The
//! lookahead player's choices there depended on what the emulator would do next, which no
//! policy could read off 64 x 64 frames (its held-out BC under the prior stayed at the
//! actions' frequencies for 16,000 steps).
//!
//! They read ALE's last 210 x 160 grayscale screen (`Atari::screen`), whose gray levels are
//! the NTSC palette's luminance, fixed per game; Seaquest's reads the submarine off the RAM
//! too.

use super::RAM_SIZE;
use super::actions::{
    DOWNFIRE, DOWNLEFTFIRE, DOWNRIGHTFIRE, FIRE, LEFT, LEFTFIRE, RIGHT, RIGHTFIRE, UPFIRE,
    UPLEFTFIRE, UPRIGHTFIRE,
};
use super::ale::SCREEN_WIDTH;
use std::ops::Range;

/// The games a screen script plays.
#[derive(Clone, Copy, Debug)]
pub(super) enum Sight {
    /// Line up under the lowest demon and shoot.
    DemonAttack,
    /// Hold the cannon's starting column and shoot; step away from lasers close by.
    DemonGuard,
    /// Swim to the boat's oxygen line while it hangs down; else line up under the lowest
    /// tentacle tip or the shark and shoot.
    NameThisGame,
    /// Fetch a diver, then hold a depth and shoot what swims level with the submarine; go
    /// up for air.
    Seaquest,
}

impl Sight {
    /// The ALE action the script takes on `screen` (Seaquest's reads `ram` too).
    pub(super) fn scripted(self, screen: &[u8], ram: &[u8; RAM_SIZE]) -> i32 {
        let screen = Screen(screen);
        match self {
            Sight::DemonAttack => demon_attack(&screen),
            Sight::DemonGuard => demon_guard(&screen),
            Sight::NameThisGame => name_this_game(&screen),
            Sight::Seaquest => seaquest(&screen, ram),
        }
    }

    /// Agent steps for which a careful player checks that its action, held, keeps every
    /// life (0: never checks). Demon Attack's lasers kill within a second; a hit shows in
    /// the lives some 15 steps later, so 20. Name This Game's threats grow slowly and the
    /// script outpaces them (at skill 1 it lost no life in 4 episodes of 1,500 steps). The
    /// guard's dodges are its own, read off the screen. Seaquest's collisions show at once in
    /// [`super::Atari::dying`], so 12 (8 kept a little less of skill 0.35's returns).
    pub(super) fn safety_depth(self) -> usize {
        match self {
            Sight::DemonAttack => 20,
            Sight::Seaquest => 12,
            Sight::DemonGuard | Sight::NameThisGame => 0,
        }
    }
}

/// A 210 x 160 grayscale screen, row-major.
struct Screen<'a>(&'a [u8]);

impl Screen<'_> {
    fn at(&self, row: usize, col: usize) -> u8 {
        self.0[row * SCREEN_WIDTH + col]
    }

    /// The middle of the leftmost and rightmost columns of `cols` that hold an `object`
    /// pixel somewhere in `rows`.
    fn centre(
        &self,
        rows: Range<usize>,
        cols: Range<usize>,
        object: impl Fn(u8) -> bool,
    ) -> Option<f32> {
        let mut marked = cols.filter(|&c| rows.clone().any(|r| object(self.at(r, c))));
        let first = marked.next()?;
        let last = marked.last().unwrap_or(first);
        Some((first + last) as f32 / 2.0)
    }
}

/// `FIRE` when `target` is within `slack` columns of `at`, else a move towards it, firing
/// (`shoot`) or not.
fn towards(at: f32, target: f32, slack: f32, shoot: bool) -> i32 {
    match (target - at, shoot) {
        (d, _) if d.abs() <= slack => FIRE,
        (d, true) if d > 0.0 => RIGHTFIRE,
        (_, true) => LEFTFIRE,
        (d, false) if d > 0.0 => RIGHT,
        _ => LEFT,
    }
}

/// Runs of columns where `marked` holds, as (first, last), split where `gap` or more
/// unmarked columns lie between two marked ones.
fn runs(marked: impl Iterator<Item = bool>, gap: usize) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    for col in marked.enumerate().filter(|(_, m)| *m).map(|(c, _)| c) {
        match out.last_mut() {
            Some(run) if col <= run.1 + gap => run.1 = col,
            _ => out.push((col, col)),
        }
    }
    out
}

/// The column nearest `at` among `columns`.
fn nearest(columns: impl Iterator<Item = f32>, at: f32) -> Option<f32> {
    columns.min_by(|a, b| (a - at).abs().total_cmp(&(b - at).abs()))
}

/// The centre of Demon Attack's cannon (rows 172-186, on black).
fn cannon(screen: &Screen) -> Option<f32> {
    screen.centre(172..187, 0..SCREEN_WIDTH, |p| p != 0)
}

/// Demon Attack on a black sky: the cannon in rows 172-186, demons above it. A demon is a
/// run at least 4 columns wide in one row; lasers and shots are 1 or 2.
fn demon_attack(screen: &Screen) -> i32 {
    let Some(cannon) = cannon(screen) else {
        return FIRE;
    };
    for row in (21..=168).rev() {
        let pixels = (0..SCREEN_WIDTH).map(|c| screen.at(row, c) != 0);
        let demons = runs(pixels, 3).into_iter().filter(|(s, e)| e - s >= 3);
        if let Some(demon) = nearest(demons.map(|(s, e)| (s + e) as f32 / 2.0), cannon) {
            return towards(cannon, demon, 3.0, true);
        }
    }
    FIRE
}

/// The column Demon Attack's guard holds: the centre of where the cannon starts.
pub const GUARD_HOME: f32 = 90.0;

/// Demon Attack held from where the cannon starts (columns 87-93): holding FIRE there
/// scored 480 to 680 and kept every life for 1,500 steps on 6 of 6 seeds (ale-py, sticky
/// actions on), where lining up under demons without a check scored 90. A laser is a run at
/// most 3 columns wide in rows 120-171; one within 10 columns of the cannon's centre, but
/// not within 1 (the cannon's own shot), sends it the other way, firing.
fn demon_guard(screen: &Screen) -> i32 {
    let Some(cannon) = cannon(screen) else {
        return FIRE;
    };
    match close_laser(screen, cannon) {
        Some(laser) if laser >= cannon => LEFTFIRE,
        Some(_) => RIGHTFIRE,
        None => towards(cannon, GUARD_HOME, 3.0, true),
    }
}

/// The column of the laser nearest the cannon at column `cannon`, if one is close enough
/// for the guard to step away from.
fn close_laser(screen: &Screen, cannon: f32) -> Option<f32> {
    let lasers = (120..172).flat_map(|row| {
        let pixels = (0..SCREEN_WIDTH).map(move |c| screen.at(row, c) != 0);
        runs(pixels, 3).into_iter().filter(|(s, e)| e - s <= 2)
    });
    let close = lasers
        .map(|(s, e)| (s + e) as f32 / 2.0)
        .filter(|c| (c - cannon).abs() > 1.0 && (c - cannon).abs() <= 10.0);
    nearest(close, cannon)
}

/// The columns of Demon Attack's cannon and of the laser its guard would step away from on
/// `screen`; None when it would not dodge.
pub(super) fn guard_laser(screen: &[u8]) -> Option<(f32, f32)> {
    let screen = Screen(screen);
    let cannon = cannon(&screen)?;
    close_laser(&screen, cannon).map(|laser| (cannon, laser))
}

/// Name This Game's water (gray 41): the diver in rows 139-152, the octopus's tentacles
/// (black) growing down from row 28, the shark (gray 170), the oxygen line (gray 170, one
/// column) let down from the boat. Columns 0-7 hold the border's ticks. A tip or the shark is
/// at least 2 columns wide; the diver's shot and the line are 1.
fn name_this_game(screen: &Screen) -> i32 {
    const WATER: u8 = 41;
    const LINE: u8 = 170;
    const FIELD: Range<usize> = 28..139;
    let Some(diver) = screen.centre(139..153, 8..SCREEN_WIDTH, |p| p != WATER) else {
        return FIRE;
    };
    let hanging = |c: &usize| FIELD.filter(|&r| screen.at(r, *c) == LINE).count() >= 20;
    if let Some(line) = (8..SCREEN_WIDTH).find(hanging) {
        return towards(diver, line as f32, 2.0, false);
    }
    let cols = 8..SCREEN_WIDTH - 1;
    let wide = |r: usize, c: usize| screen.at(r, c) != WATER && screen.at(r, c + 1) != WATER;
    let Some(lowest) = FIELD.rev().find(|&r| cols.clone().any(|c| wide(r, c))) else {
        return FIRE;
    };
    let tip_rows = lowest.saturating_sub(3).max(FIELD.start)..lowest + 1;
    let tips = cols.filter(|&c| tip_rows.clone().any(|r| wide(r, c)));
    match nearest(tips.map(|c| c as f32), diver) {
        Some(tip) => towards(diver, tip, 2.0, true),
        None => FIRE,
    }
}

/// Seaquest, from the RAM (the submarine's left column x at 70, its depth y at 97, 13 at
/// the surface to 108 at the bottom, its air at 102, 64 when full, the divers aboard at 62)
/// and from the screen (what swims level with it, on water of gray 32; the submarine is
/// gray 172 in rows y + 33 to y + 43, columns x to x + 15). Below 16 of air it goes up for
/// more; with no diver aboard it fetches the nearest in sight ([`towards_diver`]), since
/// surfacing without one costs a life; else it holds the second lane's depth (y 58) and
/// turns to fire at the nearest thing in its rows (LEFTFIRE and RIGHTFIRE also move it, so
/// it chases what it fires at to the wall). Of depths 34, 58, 82 and 106, 58 scored most.
///
/// Fetching divers alone ran into sharks (6 seeds of 3,000 steps: 310 at skill 0.5, 993 at
/// 1); with the careful player's check of 12 steps ([`Sight::safety_depth`]) mean returns
/// over 4 seeds of 3,000 steps (sticky actions on) are 80 / 690 / 1,245 / 2,035 / 2,470 at
/// skill 0 / 0.35 / 0.5 / 0.75 / 1, where holding the lane and rescuing only the divers that
/// swam into it gave 87 / 387 / 537 / 583 / 660: every surfacing cost a life, so every life
/// lasted one tank of air whatever the skill.
fn seaquest(screen: &Screen, ram: &[u8; RAM_SIZE]) -> i32 {
    const WATER: u8 = 32;
    const SUB: u8 = 172;
    const SURFACE: usize = 13;
    const DEPTH: usize = 58;
    let (x, y, air, divers) = (ram[70] as usize, ram[97] as usize, ram[102], ram[62]);
    if air < 16 && y > SURFACE {
        return UPFIRE;
    }
    if divers == 0 && y > SURFACE {
        if let Some(action) = towards_diver(screen, x, y) {
            return action;
        }
    }
    if y + 2 < DEPTH {
        return DOWNFIRE;
    }
    if y > DEPTH + 2 {
        return UPFIRE;
    }
    let rows = y + 33..y + 44; // y is at most DEPTH + 2 here: inside the screen
    let swimmer = |c: usize| {
        let p = |r: usize| screen.at(r, c);
        rows.clone()
            .any(|r| p(r) != WATER && p(r) != 0 && p(r) != SUB)
    };
    let beside = |c: &usize| *c + 2 < x || *c > x + 17;
    let centre = (x + 8) as f32;
    let swimmers = (8..SCREEN_WIDTH).filter(beside).filter(|&c| swimmer(c));
    match nearest(swimmers.map(|c| c as f32), centre) {
        Some(c) if c > centre => RIGHTFIRE,
        Some(_) => LEFTFIRE,
        None => FIRE,
    }
}

/// Seaquest's submarine heading for the nearest diver (gray 85) in the water, rows 46-149,
/// nearness weighing rows thrice; firing all the while, and never above depth 30 (the
/// surface takes a life from a submarine with no diver aboard). None when none is in sight.
fn towards_diver(screen: &Screen, x: usize, y: usize) -> Option<i32> {
    const DIVER: u8 = 85;
    let (row, col) = ((y + 38) as i32, (x + 8) as i32);
    let divers = (46..150).flat_map(|r| (8..SCREEN_WIDTH).map(move |c| (r, c)));
    let (dr, dc) = divers
        .filter(|&(r, c)| screen.at(r, c) == DIVER)
        .map(|(r, c)| (r as i32 - row, c as i32 - col))
        .min_by_key(|(dr, dc)| 3 * dr.abs() + dc.abs())?;
    let vertical = match dr {
        _ if dr < -3 && y > 30 => Some(true),
        _ if dr > 3 => Some(false),
        _ => None,
    };
    let horizontal = match dc {
        _ if dc > 4 => Some(true),
        _ if dc < -4 => Some(false),
        _ => None,
    };
    Some(match (vertical, horizontal) {
        (Some(true), Some(true)) => UPRIGHTFIRE,
        (Some(true), Some(false)) => UPLEFTFIRE,
        (Some(false), Some(true)) => DOWNRIGHTFIRE,
        (Some(false), Some(false)) => DOWNLEFTFIRE,
        (Some(true), None) => UPFIRE,
        (Some(false), None) => DOWNFIRE,
        (None, Some(true)) => RIGHTFIRE,
        (None, Some(false)) => LEFTFIRE,
        (None, None) => FIRE,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::atari::ale::SCREEN_HEIGHT;

    fn screen(background: u8) -> Vec<u8> {
        vec![background; SCREEN_WIDTH * SCREEN_HEIGHT]
    }

    fn paint(screen: &mut [u8], rows: Range<usize>, cols: Range<usize>, gray: u8) {
        for r in rows {
            for c in cols.clone() {
                screen[r * SCREEN_WIDTH + c] = gray;
            }
        }
    }

    #[test]
    fn demon_attack_lines_up_under_the_lowest_demon_and_ignores_thin_lasers() {
        let mut s = screen(0);
        paint(&mut s, 175..185, 38..46, 115); // the cannon, centre 41.5
        paint(&mut s, 60..64, 120..128, 148); // a high demon on the right
        paint(&mut s, 100..104, 10..18, 148); // the lowest demon, on the left
        paint(&mut s, 140..150, 60..61, 176); // a laser, lower still but one column wide
        assert_eq!(Sight::DemonAttack.scripted(&s, &[0; RAM_SIZE]), LEFTFIRE);
        paint(&mut s, 100..104, 10..18, 0);
        assert_eq!(Sight::DemonAttack.scripted(&s, &[0; RAM_SIZE]), RIGHTFIRE);
        paint(&mut s, 120..124, 39..46, 148); // one right above the cannon
        assert_eq!(Sight::DemonAttack.scripted(&s, &[0; RAM_SIZE]), FIRE);
    }

    #[test]
    fn the_demon_guard_holds_its_column_and_steps_away_from_close_lasers() {
        let mut s = screen(0);
        paint(&mut s, 175..185, 87..94, 115); // the cannon at home, centre 90
        paint(&mut s, 60..64, 20..28, 148); // a demon far off: not its business
        assert_eq!(Sight::DemonGuard.scripted(&s, &[0; RAM_SIZE]), FIRE);
        assert_eq!(guard_laser(&s), None);
        paint(&mut s, 130..140, 95..96, 176); // a laser 5 columns to the right
        assert_eq!(Sight::DemonGuard.scripted(&s, &[0; RAM_SIZE]), LEFTFIRE);
        assert_eq!(guard_laser(&s), Some((90.0, 95.0)));
        paint(&mut s, 150..160, 86..87, 176); // a nearer one, 4 columns to the left
        assert_eq!(Sight::DemonGuard.scripted(&s, &[0; RAM_SIZE]), RIGHTFIRE);
        assert_eq!(guard_laser(&s), Some((90.0, 86.0)));
        paint(&mut s, 130..160, 80..100, 0); // the lasers gone
        paint(&mut s, 140..150, 90..91, 176); // its own shot, straight above: no laser
        paint(&mut s, 150..154, 100..106, 148); // a demon close by, wide: no laser
        assert_eq!(Sight::DemonGuard.scripted(&s, &[0; RAM_SIZE]), FIRE);
        assert_eq!(guard_laser(&s), None);
        let mut away = screen(0);
        paint(&mut away, 175..185, 40..47, 115); // pushed off to the left
        assert_eq!(
            Sight::DemonGuard.scripted(&away, &[0; RAM_SIZE]),
            RIGHTFIRE,
            "back home"
        );
        assert_eq!(guard_laser(&away), None, "walking home is no dodge");
    }

    #[test]
    fn name_this_game_takes_the_oxygen_line_first_then_the_lowest_tip() {
        let mut s = screen(41);
        paint(&mut s, 142..150, 28..36, 147); // the diver, centre 31.5
        paint(&mut s, 28..60, 100..104, 0); // a short tentacle on the right
        paint(&mut s, 28..80, 50..54, 0); // the lowest tip, right of the diver
        assert_eq!(Sight::NameThisGame.scripted(&s, &[0; RAM_SIZE]), RIGHTFIRE);
        paint(&mut s, 28..138, 12..13, 170); // the oxygen line, left of the diver
        assert_eq!(
            Sight::NameThisGame.scripted(&s, &[0; RAM_SIZE]),
            LEFT,
            "no shooting on the way"
        );
        paint(&mut s, 28..138, 12..13, 41);
        paint(&mut s, 28..90, 30..33, 0); // a lower tip straight above
        assert_eq!(Sight::NameThisGame.scripted(&s, &[0; RAM_SIZE]), FIRE);
        paint(&mut s, 100..104, 120..130, 170); // the shark, lower still
        assert_eq!(Sight::NameThisGame.scripted(&s, &[0; RAM_SIZE]), RIGHTFIRE);
        paint(&mut s, 120..126, 10..11, 170); // a shot, one column wide: not a target
        assert_eq!(Sight::NameThisGame.scripted(&s, &[0; RAM_SIZE]), RIGHTFIRE);
    }

    #[test]
    fn seaquest_dives_to_its_lane_turns_to_the_nearest_swimmer_and_goes_up_for_air() {
        let mut ram = [0u8; RAM_SIZE];
        let (x, y, air) = (70, 97, 102);
        ram[x] = 100;
        ram[air] = 64;
        ram[62] = 1; // a diver aboard: no need to fetch one
        let mut s = screen(32);
        paint(&mut s, 0..210, 0..8, 0); // the border
        let seaquest = |s: &[u8], ram: &[u8; RAM_SIZE]| seaquest(&Screen(s), ram);
        ram[y] = 13;
        assert_eq!(seaquest(&s, &ram), DOWNFIRE, "from the surface");
        ram[y] = 80;
        assert_eq!(seaquest(&s, &ram), UPFIRE, "below its lane");
        ram[y] = 58;
        paint(&mut s, 91..101, 100..116, 172); // the submarine, columns 100-115
        assert_eq!(seaquest(&s, &ram), FIRE, "nothing level with it");
        paint(&mut s, 60..70, 130..138, 147); // a shark in the lane above: not its business
        assert_eq!(seaquest(&s, &ram), FIRE);
        paint(&mut s, 92..100, 140..148, 147); // a shark on the right, level with it
        assert_eq!(seaquest(&s, &ram), RIGHTFIRE);
        paint(&mut s, 94..98, 84..90, 85); // a diver on the left, nearer
        assert_eq!(seaquest(&s, &ram), LEFTFIRE);
        ram[air] = 15;
        assert_eq!(seaquest(&s, &ram), UPFIRE, "out of air");
    }

    #[test]
    fn seaquest_with_no_diver_aboard_fetches_the_nearest_but_stays_off_the_surface() {
        let mut ram = [0u8; RAM_SIZE];
        let (x, y, air) = (70, 97, 102);
        ram[air] = 64;
        ram[x] = 100; // the submarine's centre is column 108
        ram[y] = 58; // its centre row 96
        let mut s = screen(32);
        let seaquest = |s: &[u8], ram: &[u8; RAM_SIZE]| seaquest(&Screen(s), ram);
        assert_eq!(seaquest(&s, &ram), FIRE, "no diver in sight: hold the lane");
        paint(&mut s, 118..122, 40..46, 85); // a diver below, far to the left
        assert_eq!(seaquest(&s, &ram), DOWNLEFTFIRE);
        paint(&mut s, 70..74, 120..126, 85); // one above, nearer by rows and columns
        assert_eq!(seaquest(&s, &ram), UPRIGHTFIRE);
        paint(&mut s, 70..74, 120..126, 32);
        paint(&mut s, 50..54, 120..126, 85);
        ram[y] = 30; // as high as it goes for a diver: its centre row 68
        assert_eq!(seaquest(&s, &ram), RIGHTFIRE, "not up to the surface");
        ram[62] = 1;
        ram[y] = 58;
        assert_eq!(seaquest(&s, &ram), FIRE, "one aboard: back to the lane");
        ram[air] = 15;
        ram[62] = 0;
        assert_eq!(seaquest(&s, &ram), UPFIRE, "out of air, diver or not");
    }

    #[test]
    fn runs_split_at_gaps_of_the_gap_or_more() {
        let marked = [true, false, false, true, false, false, false, true, true];
        assert_eq!(runs(marked.into_iter(), 3), vec![(0, 3), (7, 8)]);
    }
}
