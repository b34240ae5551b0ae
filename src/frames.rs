//! A sequence of observed shapes, `frame,x_m,y_m,z_m` (optionally `,s_m`: each point's
//! measured arc length from the clamp, as in a points file): the rows of one frame together,
//! from the clamp to the tip, frames in increasing order. Read as it arrives (a file, or stdin from
//! a camera or a sensor): a frame ends at the first row of the next frame, at an empty line
//! (which a live source writes after each frame so that it is estimated at once), or at the
//! end of the input. A frame with a bad row (not four numbers, not finite, out of order) is
//! an error of that frame only; the reader goes on with the next.

use std::io::BufRead;

use nalgebra::Vector3;

/// The header of a frames file.
pub const HEADER: &str = "frame,x_m,y_m,z_m";
/// The header of a frames file with measured arc lengths.
pub const HEADER_WITH_ARC: &str = "frame,x_m,y_m,z_m,s_m";

/// One frame's points \[m\].
#[derive(Debug, Clone, PartialEq)]
pub struct FramePoints {
    /// The frame number of its rows.
    pub frame: u64,
    /// Points, global frame, from the clamp to the tip \[m\].
    pub points_m: Vec<Vector3<f64>>,
    /// Their measured arc lengths from the clamp \[m\] (the `s_m` column), if given.
    pub s_m: Option<Vec<f64>>,
    /// The input line of its first row (1-based).
    pub line: usize,
}

/// A frame that cannot be estimated, or an input that cannot be read on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    /// A frame with a bad row: skipped, the reader goes on.
    #[error("{source_name}:{line}: frame {}: {message}", frame.map_or("?".to_string(), |f| f.to_string()))]
    BadFrame {
        /// Where the frames come from.
        source_name: String,
        /// The frame number, where its rows gave one.
        frame: Option<u64>,
        /// The line of the first bad row.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A photograph of `track --images` from which no points could be extracted: skipped.
    #[error("{}: frame {frame}: {message}", path.display())]
    BadImage {
        /// The photograph.
        path: std::path::PathBuf,
        /// Its frame number (its place in the sorted list).
        frame: u64,
        /// What is wrong.
        message: String,
    },
    /// The header is wrong, or the input cannot be read: nothing more can be read.
    #[error("{source_name}:{line}: {message}")]
    Fatal {
        /// Where the frames come from.
        source_name: String,
        /// The line.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

impl FrameError {
    /// Whether the reader can go on after it.
    pub fn is_fatal(&self) -> bool {
        matches!(self, Self::Fatal { .. })
    }
}

/// A frame being collected.
#[derive(Debug)]
struct Pending {
    frame: u64,
    points_m: Vec<Vector3<f64>>,
    s_m: Vec<f64>,
    line: usize,
    bad: Option<(usize, String)>,
}

/// Reads frames one at a time from `input` (an iterator of [`FramePoints`] or errors).
pub struct FrameReader<R> {
    input: R,
    source_name: String,
    line: usize,
    header_read: bool,
    /// The header has the `s_m` column.
    with_arc: bool,
    pending: Option<Pending>,
    last_frame: Option<u64>,
    done: bool,
}

impl<R: BufRead> FrameReader<R> {
    /// A reader of `input`, named `source_name` in errors (a path, or "stdin").
    pub fn new(input: R, source_name: impl Into<String>) -> Self {
        Self {
            input,
            source_name: source_name.into(),
            line: 0,
            header_read: false,
            with_arc: false,
            pending: None,
            last_frame: None,
            done: false,
        }
    }

    fn fatal(&self, message: String) -> FrameError {
        FrameError::Fatal { source_name: self.source_name.clone(), line: self.line, message }
    }

    /// The pending frame as an item, if any.
    fn finish(&mut self) -> Option<Result<FramePoints, FrameError>> {
        let p = self.pending.take()?;
        self.last_frame = Some(p.frame);
        Some(match p.bad {
            None => {
                let s_m = self.with_arc.then_some(p.s_m);
                Ok(FramePoints { frame: p.frame, points_m: p.points_m, s_m, line: p.line })
            }
            Some((line, message)) => {
                Err(FrameError::BadFrame { source_name: self.source_name.clone(), frame: Some(p.frame), line, message })
            }
        })
    }

    /// Take one data row; Some(item) when it completes the frame before it.
    fn row(&mut self, text: &str) -> Option<Result<FramePoints, FrameError>> {
        let fields: Vec<&str> = text.split(',').map(str::trim).collect();
        let frame = fields.first().and_then(|f| f.parse::<u64>().ok());
        let Some(frame) = frame else {
            let message = format!("`{}` is not a frame number (a non-negative integer)", fields[0]);
            // A row without a frame number belongs to the frame being read, if any.
            return match &mut self.pending {
                Some(p) => {
                    p.bad.get_or_insert((self.line, message));
                    None
                }
                None => Some(Err(FrameError::BadFrame {
                    source_name: self.source_name.clone(),
                    frame: None,
                    line: self.line,
                    message,
                })),
            };
        };
        let done = match &self.pending {
            Some(p) if p.frame != frame => self.finish(),
            _ => None,
        };
        let line = self.line;
        let last = self.last_frame;
        let p = self.pending.get_or_insert_with(|| Pending {
            frame,
            points_m: Vec::new(),
            s_m: Vec::new(),
            line,
            bad: None,
        });
        if p.points_m.is_empty()
            && p.bad.is_none()
            && let Some(last) = last
            && frame <= last
        {
            p.bad = Some((line, format!("frames out of order: frame {frame} after frame {last}")));
        }
        match parse_row(&fields, self.with_arc) {
            Ok((x, s)) => {
                p.points_m.push(x);
                p.s_m.extend(s);
            }
            Err(message) => {
                p.bad.get_or_insert((line, message));
            }
        }
        done
    }
}

/// The point of a row's fields (the frame number first), and its arc length when the header
/// has `s_m`.
fn parse_row(fields: &[&str], with_arc: bool) -> Result<(Vector3<f64>, Option<f64>), String> {
    let (header, want) = if with_arc { (HEADER_WITH_ARC, 5) } else { (HEADER, 4) };
    if fields.len() != want {
        return Err(format!("{} fields where `{header}` has {want} (a partial row?)", fields.len()));
    }
    let mut v = [0.0; 4];
    for (k, name) in ["x_m", "y_m", "z_m", "s_m"].iter().take(want - 1).enumerate() {
        let x: f64 = fields[k + 1].parse().map_err(|_| format!("{name} `{}` is not a number", fields[k + 1]))?;
        if !x.is_finite() {
            return Err(format!("{name} = {x} is not finite"));
        }
        v[k] = x;
    }
    Ok((Vector3::new(v[0], v[1], v[2]), with_arc.then_some(v[3])))
}

impl<R: BufRead> Iterator for FrameReader<R> {
    type Item = Result<FramePoints, FrameError>;

    fn next(&mut self) -> Option<Self::Item> {
        let mut buf = String::new();
        loop {
            if self.done {
                return self.finish();
            }
            buf.clear();
            let read = match self.input.read_line(&mut buf) {
                Ok(n) => n,
                Err(e) => {
                    self.done = true;
                    self.pending = None;
                    return Some(Err(self.fatal(format!("cannot read on: {e}"))));
                }
            };
            if read == 0 {
                self.done = true;
                continue;
            }
            self.line += 1;
            let text = if self.line == 1 { buf.trim_start_matches('\u{feff}').trim() } else { buf.trim() };
            if !self.header_read {
                if text.is_empty() {
                    continue;
                }
                self.header_read = true;
                let header: Vec<String> = text.split(',').map(|f| f.trim().to_string()).collect();
                let joined = header.join(",");
                if joined != HEADER && joined != HEADER_WITH_ARC {
                    self.done = true;
                    let hint =
                        if header.len() == 3 { " (the points of one shape go to `estimate --points`)" } else { "" };
                    return Some(Err(
                        self.fatal(format!("the header is `{text}`, expected `{HEADER}` or `{HEADER_WITH_ARC}`{hint}"))
                    ));
                }
                self.with_arc = joined == HEADER_WITH_ARC;
                continue;
            }
            if text.is_empty() {
                if let Some(item) = self.finish() {
                    return Some(item);
                }
                continue;
            }
            if let Some(item) = self.row(text) {
                return Some(item);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str) -> Vec<Result<FramePoints, FrameError>> {
        FrameReader::new(text.as_bytes(), "frames.csv").collect()
    }

    #[test]
    fn frames_end_at_the_next_frame_an_empty_line_or_the_end() {
        let f = read("frame,x_m,y_m,z_m\n0,0,0,0\n0,0,0,0.1\n\n1,0,0,0\n1,0.001,0,0.1\n2,0,0,0\n");
        let ok: Vec<(u64, usize)> =
            f.iter().map(|r| r.as_ref().map(|p| (p.frame, p.points_m.len())).unwrap()).collect();
        assert_eq!(ok, [(0, 2), (1, 2), (2, 1)]);
        assert_eq!(f[1].as_ref().unwrap().points_m[1], Vector3::new(0.001, 0.0, 0.1));
    }

    #[test]
    fn a_bad_frame_is_an_error_of_its_own_and_reading_goes_on() {
        let f = read("frame,x_m,y_m,z_m\n0,0,0,0\n1,0,nan,0\n1,0,0,1\n0,0,0,2\n2,0,0,0\n3,0,0");
        assert!(f[0].is_ok());
        let msg = f[1].as_ref().unwrap_err().to_string();
        assert!(msg.contains("frames.csv:3: frame 1") && msg.contains("not finite"), "{msg}");
        let msg = f[2].as_ref().unwrap_err().to_string();
        assert!(msg.contains("out of order: frame 0 after frame 1"), "{msg}");
        assert_eq!(f[3].as_ref().map(|p| p.frame), Ok(2));
        let msg = f[4].as_ref().unwrap_err().to_string();
        assert!(msg.contains("frame 3") && msg.contains("partial row"), "{msg}");
        assert_eq!(f.len(), 5);
    }

    #[test]
    fn a_byte_order_mark_and_crlf_are_read() {
        let f = read("\u{feff}frame,x_m,y_m,z_m\r\n0,0,0,0\r\n0,0,0,0.1\r\n");
        assert_eq!(f.len(), 1);
        assert_eq!(f[0].as_ref().map(|p| p.points_m.len()), Ok(2));
    }

    #[test]
    fn an_s_m_column_is_read_with_each_frame() {
        let f = read("frame,x_m,y_m,z_m,s_m\n0,0,0,0.02,0.02\n0,0,0,0.1,0.1\n1,0,0,0.03,0.03\n1,0,0,0.1\n");
        assert_eq!(f[0].as_ref().map(|p| p.s_m.clone()), Ok(Some(vec![0.02, 0.1])));
        let msg = f[1].as_ref().unwrap_err().to_string();
        assert!(msg.contains("frame 1") && msg.contains("4 fields where `frame,x_m,y_m,z_m,s_m` has 5"), "{msg}");
        let plain = read("frame,x_m,y_m,z_m\n0,0,0,0\n");
        assert_eq!(plain[0].as_ref().map(|p| p.s_m.clone()), Ok(None));
    }

    #[test]
    fn a_wrong_header_is_fatal() {
        let f = read("x_m,y_m,z_m\n0,0,0\n");
        assert_eq!(f.len(), 1);
        let e = f[0].as_ref().unwrap_err();
        assert!(e.is_fatal() && e.to_string().contains("estimate --points"), "{e}");
    }
}
