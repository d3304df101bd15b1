//! A G-code subset for the arm, read with the `gcode` crate: the XY plane of the program
//! is the arm's workspace, shifted by the spec's `origin_m`.
//!
//! Supported: `G0` (rapid line), `G1` (line at the feed), `G2`/`G3` (clockwise /
//! counter-clockwise arc, centre form `I J` relative to the start or radius form `R`,
//! `R < 0` for the longer arc; end point equal to the start with `I J` gives a full
//! circle), `F` (feed, units per minute), `G90`/`G91` (absolute / incremental `X Y`),
//! `G20`/`G21` (inch / mm), `G17` (the XY plane, the only one), `M2`/`M30` (end of
//! program), comments, `N` line numbers and `%`. Modal as in RS-274: the motion mode,
//! the feed, units and distance mode persist; a block of `X`/`Y` words alone moves in the
//! current motion mode. Everything else (`Z`, `G4`, `M3`, `T1`, `S`, parameters...) is
//! an error naming the word and the line. Moves of zero length are skipped.
//!
//! Numbers are read from the source text in full double precision (the crate's own
//! values are `f32`), through the spans it gives every word.

use crate::geometry::{Arc, Line, Primitive, add, scale};

/// One move of a program.
#[derive(Debug, Clone, PartialEq)]
pub struct GcodeMove {
    /// Geometry in the arm's base frame, m.
    pub prim: Primitive,
    /// `G0`: at the rapid speed.
    pub rapid: bool,
    /// Programmed feed, m/s (`INFINITY` for rapids).
    pub feed_m_s: f64,
    /// 1-based line of the block.
    pub line: u32,
    /// The block's text.
    pub text: String,
}

/// An error in a program: the line and what is wrong (naming the word).
#[derive(Debug, Clone, PartialEq)]
pub struct GcodeError {
    /// 1-based line.
    pub line: u32,
    /// What is wrong.
    pub problem: String,
}

/// Units of `X Y I J R F`.
#[derive(Clone, Copy)]
enum Units {
    Mm,
    Inch,
}

impl Units {
    fn m(self) -> f64 {
        match self {
            Units::Mm => 1e-3,
            Units::Inch => 25.4e-3,
        }
    }
}

/// At most this many errors are reported per program.
const MAX_ERRORS: usize = 50;

/// Interpret `src` starting at `start_m` (base frame), with program zero at
/// `origin_m`. `arc_tolerance_m` bounds how far the end point of a centre-form arc may
/// be off the circle through its start.
pub fn interpret(
    src: &str,
    origin_m: [f64; 2],
    start_m: [f64; 2],
    arc_tolerance_m: f64,
) -> Result<Vec<GcodeMove>, Vec<GcodeError>> {
    let program = match gcode::parse(src) {
        Ok(p) => p,
        Err(diags) => {
            return Err(diags
                .iter()
                .take(MAX_ERRORS)
                .map(|d| GcodeError {
                    line: d.span.line as u32 + 1,
                    problem: format!("cannot parse: {}", d.kind),
                })
                .collect());
        }
    };
    let mut errors = Vec::new();
    let mut moves = Vec::new();
    let mut units = Units::Mm;
    let mut incremental = false;
    let mut motion: Option<u32> = None;
    let mut feed_m_s: Option<f64> = None;
    let mut pos = start_m;
    'blocks: for block in &program.blocks {
        if errors.len() >= MAX_ERRORS {
            break;
        }
        let line = block.span.line as u32 + 1;
        let text = src
            .get(block.span.start..block.span.end())
            .unwrap_or("")
            .trim()
            .to_string();
        let mut err = |problem: String| errors.push(GcodeError { line, problem });
        // words of the block, with full-precision values from the source text
        let mut words: Vec<(char, f64)> = Vec::new();
        let mut gs: Vec<(u32, Option<u32>)> = Vec::new();
        let mut end = false;
        let mut bad = false;
        let mut args: Vec<&gcode::Argument> = Vec::new();
        for code in &block.codes {
            match code {
                gcode::Code::General(g) => {
                    gs.push((g.number.major(), g.number.minor().map(|m| m.get())));
                    args.extend(g.args.iter());
                }
                gcode::Code::Miscellaneous(m) => {
                    let n = m.number.major();
                    if (n == 2 || n == 30) && m.number.minor().is_none() && m.args.is_empty() {
                        end = true;
                    } else {
                        err(format!(
                            "unsupported word M{} (the subset has M2 and M30 only)",
                            m.number
                        ));
                        bad = true;
                    }
                }
                gcode::Code::ToolChange(t) => {
                    err(format!("unsupported word T{} (no tools)", t.number));
                    bad = true;
                }
                _ => {
                    err(format!("unsupported code `{code}`"));
                    bad = true;
                }
            }
        }
        let mut word = |letter: char, value: &gcode::Value, span: gcode::core::Span| {
            let l = letter.to_ascii_uppercase();
            let v = match value {
                gcode::Value::Literal(f) => src
                    .get(span.start..span.end())
                    .and_then(|t| t.get(1..))
                    .and_then(|t| t.trim().parse::<f64>().ok())
                    .unwrap_or(*f as f64),
                _ => {
                    return Err(format!(
                        "unsupported word {l}{value}: parameters are not in the subset"
                    ));
                }
            };
            if !matches!(l, 'X' | 'Y' | 'I' | 'J' | 'R' | 'F') {
                return Err(format!(
                    "unsupported word {l}{} (the subset has X Y I J R F; the arm moves in the XY plane only)",
                    value
                ));
            }
            if !v.is_finite() {
                return Err(format!("word {l} is not a finite number"));
            }
            if words.iter().any(|(c, _)| *c == l) {
                return Err(format!("word {l} appears twice in the block"));
            }
            words.push((l, v));
            Ok(())
        };
        let mut block_motion = None;
        for (g, minor) in gs {
            match (g, minor) {
                (0..=3, None) => {
                    if block_motion.is_some() {
                        err(format!(
                            "two motion words in one block (G{g} after another)"
                        ));
                        bad = true;
                    }
                    block_motion = Some(g);
                }
                (17, None) => {}
                (20, None) => units = Units::Inch,
                (21, None) => units = Units::Mm,
                (90, None) => incremental = false,
                (91, None) => incremental = true,
                (g, Some(m)) => {
                    err(format!("unsupported word G{g}.{m}"));
                    bad = true;
                }
                (g, None) => {
                    err(format!(
                        "unsupported word G{g} (the subset has G0 G1 G2 G3 G17 G20 G21 G90 G91)"
                    ));
                    bad = true;
                }
            }
        }
        for a in args {
            if let Err(e) = word(a.letter, &a.value, a.span) {
                err(e);
                bad = true;
            }
        }
        for w in &block.word_addresses {
            if let Err(e) = word(w.letter, &w.value, w.span) {
                err(e);
                bad = true;
            }
        }
        if bad {
            continue;
        }
        let get = |c: char| words.iter().find(|(l, _)| *l == c).map(|(_, v)| *v);
        let u = units.m();
        if let Some(f) = get('F') {
            if f <= 0.0 {
                err(format!("feed F{f} must be > 0"));
                continue;
            }
            feed_m_s = Some(f * u / 60.0);
        }
        if let Some(m) = block_motion {
            motion = Some(m);
        }
        let (x, y, i, j, r) = (get('X'), get('Y'), get('I'), get('J'), get('R'));
        let moves_here = x.is_some() || y.is_some() || i.is_some() || j.is_some() || r.is_some();
        if moves_here {
            let Some(m) = motion else {
                err("X/Y/I/J/R words without a motion mode (give G0, G1, G2 or G3 first)".into());
                continue;
            };
            let target = if incremental {
                [pos[0] + x.unwrap_or(0.0) * u, pos[1] + y.unwrap_or(0.0) * u]
            } else {
                [
                    x.map_or(pos[0], |v| origin_m[0] + v * u),
                    y.map_or(pos[1], |v| origin_m[1] + v * u),
                ]
            };
            let feed = if m == 0 {
                f64::INFINITY
            } else {
                match feed_m_s {
                    Some(f) => f,
                    None => {
                        err(format!(
                            "G{m} without a feed rate: give F before or in this block"
                        ));
                        continue;
                    }
                }
            };
            let prim = match m {
                0 | 1 => {
                    if i.is_some() || j.is_some() || r.is_some() {
                        err(format!("word I, J or R on a straight move G{m}"));
                        continue;
                    }
                    match Line::new(pos, target) {
                        Some(l) => Primitive::Line(l),
                        None => continue, // zero length: nothing to do
                    }
                }
                _ => {
                    let ccw = m == 3;
                    let res = match (r, i.is_some() || j.is_some()) {
                        (Some(_), true) => {
                            err(format!("G{m} with both R and I/J: give one form"));
                            continue;
                        }
                        (None, false) => {
                            err(format!("G{m} needs the centre (I, J) or the radius (R)"));
                            continue;
                        }
                        (Some(rv), false) => {
                            Arc::from_radius(pos, target, rv * u, ccw, arc_tolerance_m)
                        }
                        (None, true) => {
                            let c = add(pos, scale([i.unwrap_or(0.0), j.unwrap_or(0.0)], u));
                            Arc::from_centre(pos, target, c, ccw, arc_tolerance_m)
                        }
                    };
                    match res {
                        Ok(a) => Primitive::Arc(a),
                        Err(e) => {
                            err(format!("G{m}: {}", e.0));
                            continue;
                        }
                    }
                }
            };
            pos = target;
            moves.push(GcodeMove {
                prim,
                rapid: m == 0,
                feed_m_s: feed,
                line,
                text: text.clone(),
            });
        }
        if end {
            break 'blocks;
        }
    }
    if !errors.is_empty() {
        return Err(errors);
    }
    if moves.is_empty() {
        return Err(vec![GcodeError {
            line: 1,
            problem: "the program has no move".into(),
        }]);
    }
    Ok(moves)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::dist;

    const O: [f64; 2] = [0.25, 0.0];

    /// A program of every supported word: absolute and incremental moves, inch and
    /// mm, a modal block of bare X/Y, an arc in centre and radius form, a full circle;
    /// each move ends where it was programmed, feeds are converted from units/min.
    #[test]
    fn supported_subset() {
        let src = "%\n(square) G21 G90 G17\nN10 G0 X-20 Y-20\nG1 X20 F600\nY20\nG91 G1 X-10 Y0\nG90 G3 X0 Y10 I0 J-10\nG2 X0 Y10 I0 J-5\nG20 G1 X0 Y0 F10\nG21 G2 X0 Y0 R10\nM30\nG1 X50\n";
        let e = interpret(src, O, O, 1e-9);
        let src2 = src.replace("G2 X0 Y0 R10", "G2 X10 Y-10 R10");
        let m = interpret(&src2, O, O, 1e-9).unwrap();
        assert!(e.is_err(), "R form with equal end points is refused");
        assert_eq!(m.len(), 8);
        let ends = [
            [0.23, -0.02],
            [0.27, -0.02],
            [0.27, 0.02],
            [0.26, 0.02],
            [0.25, 0.01],
            [0.25, 0.01],
            [0.25, 0.0],
            [0.26, -0.01],
        ];
        for (mv, e) in m.iter().zip(ends) {
            assert!(
                dist(mv.prim.to_m(), e) < 1e-15,
                "line {}: {:?} vs {e:?}",
                mv.line,
                mv.prim.to_m()
            );
        }
        assert!(m[0].rapid && m[0].feed_m_s.is_infinite());
        assert!((m[1].feed_m_s - 0.01).abs() < 1e-15);
        assert_eq!(m[2].line, 5);
        assert!((m[6].feed_m_s - 10.0 * 25.4e-3 / 60.0).abs() < 1e-15);
        // the full circle of line 8 (end equals start with I J)
        match m[5].prim {
            Primitive::Arc(a) => assert!((a.sweep_rad + std::f64::consts::TAU).abs() < 1e-12),
            _ => panic!("not an arc"),
        }
        match m[4].prim {
            Primitive::Arc(a) => {
                assert!(a.sweep_rad > 0.0);
                assert!((a.radius_m - 0.01).abs() < 1e-15);
            }
            _ => panic!("not an arc"),
        }
    }

    /// Unsupported words are errors naming the word and its line; so are a move
    /// without a feed, a bare X without a motion mode and a syntax error.
    #[test]
    fn errors_name_word_and_line() {
        let cases = [
            ("G21\nG1 X1 Y1 Z3 F100\n", 2, "Z3"),
            ("G21\nM3 S1000\n", 2, "M3"),
            ("G21\n\nG4 P1\n", 3, "G4"),
            ("T1\n", 1, "T1"),
            ("G21\nG1 X10\n", 2, "feed"),
            ("X10\n", 1, "motion mode"),
            ("G1 F100 X1\nG1 X#1\n", 2, "parse"),
            ("G1 F100 X1 X2\n", 1, "twice"),
            ("G1 F100\nG2 X10 Y0 I1 J0\n", 2, "differ"),
            ("G90.1\n", 1, "G90.1"),
            ("G18\n", 1, "G18"),
        ];
        for (src, line, word) in cases {
            let e = interpret(src, O, O, 1e-6).unwrap_err();
            assert_eq!(e[0].line, line, "{src:?}: {e:?}");
            assert!(e[0].problem.contains(word), "{src:?}: {}", e[0].problem);
        }
    }
}
