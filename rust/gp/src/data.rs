//! Training data: inputs, observations, replicate counts and (for custom
//! feature maps) precomputed features; and [`Csv`], the one reader of
//! tabular data files (`hetbo fit`, an experiment's `prior("data.csv", …)`).

use crate::error::{Error, Result};
use crate::FeatureMap;
use std::path::{Path, PathBuf};

/// Observations (x_i, y_i) for the GP.
///
/// **Repeated episodes.** Rows with the same x are kept as replicates: each
/// row is one observation with its own noise term. This is exact (the GP
/// posterior equals the one from averaged data) and keeps the spread between
/// replicates visible to the noise model, which averaging would hide. When
/// only the mean of n_r episodes is known, give it as one row with
/// [`Data::with_counts`]: its noise variance is then σ_ν(x)²/n_r, so σ_ν is
/// always the standard deviation of a *single* episode's return.
///
/// **Replicates, HetGP style** ([`Data::from_replicates`]): one row per
/// distinct point with the mean ȳ_i of its c_i returns, plus their
/// within-point sum of squares S_i = Σ_j (y_ij − ȳ_i)². The likelihood then
/// factorises exactly into the GP likelihood of the means (noise
/// σ_ν(x_i)²/c_i) and S_i ~ σ_ν(x_i)²·χ²(c_i − 1) (Binois, Gramacy and
/// Ludkovski 2018, eq. 7): the noise model sees c_i − 1 degrees of freedom
/// per point that the means cannot absorb, at the cost of an n × n rather
/// than a Σc_i × Σc_i factorisation.
#[derive(Clone, Debug)]
pub struct Data {
    pub(crate) x: Vec<f64>,
    pub(crate) dim: usize,
    pub(crate) y: Vec<f64>,
    pub(crate) counts: Vec<f64>,
    /// Within-point sums of squares S_i of the replicates (None: only the
    /// means are known).
    pub(crate) ss: Option<Vec<f64>>,
    /// Custom features, row-major n × m.
    pub(crate) phi: Option<(usize, Vec<f64>)>,
}

impl Data {
    /// Data from points `x` (all of one dimension ≥ 1) and observations `y`.
    /// Every value must be finite.
    pub fn new(x: Vec<Vec<f64>>, y: Vec<f64>) -> Result<Data> {
        if x.is_empty() {
            return Err(Error::InvalidData("no observations".into()));
        }
        if x.len() != y.len() {
            return Err(Error::Dimension {
                what: "y (one value per point)".into(),
                expected: x.len(),
                got: y.len(),
            });
        }
        let dim = x[0].len();
        if dim == 0 {
            return Err(Error::InvalidData("points have dimension 0".into()));
        }
        let mut flat = Vec::with_capacity(x.len() * dim);
        for (i, p) in x.iter().enumerate() {
            if p.len() != dim {
                return Err(Error::Dimension {
                    what: format!("point {i}"),
                    expected: dim,
                    got: p.len(),
                });
            }
            if let Some(d) = p.iter().position(|v| !v.is_finite()) {
                return Err(Error::InvalidData(format!(
                    "x[{i}][{d}] = {} is not finite",
                    p[d]
                )));
            }
            flat.extend_from_slice(p);
        }
        if let Some(i) = y.iter().position(|v| !v.is_finite()) {
            return Err(Error::InvalidData(format!(
                "y[{i}] = {} is not finite",
                y[i]
            )));
        }
        let n = y.len();
        Ok(Data {
            x: flat,
            dim,
            y,
            counts: vec![1.0; n],
            ss: None,
            phi: None,
        })
    }

    /// One row per point from its replicate returns `reps[i]` (≥ 1 each):
    /// the mean, the count and the within-point sum of squares, so the fit
    /// learns σ_ν from the spread between replicates as well as from the
    /// means (see the type's doc).
    pub fn from_replicates(x: Vec<Vec<f64>>, reps: &[Vec<f64>]) -> Result<Data> {
        if reps.len() != x.len() {
            return Err(Error::Dimension {
                what: "replicate groups (one per point)".into(),
                expected: x.len(),
                got: reps.len(),
            });
        }
        let mut means = Vec::with_capacity(reps.len());
        let mut counts = Vec::with_capacity(reps.len());
        let mut ss = Vec::with_capacity(reps.len());
        for (i, r) in reps.iter().enumerate() {
            if r.is_empty() {
                return Err(Error::InvalidData(format!("point {i} has no returns")));
            }
            if let Some(j) = r.iter().position(|v| !v.is_finite()) {
                return Err(Error::InvalidData(format!(
                    "return {j} of point {i} = {} is not finite",
                    r[j]
                )));
            }
            let m = r.iter().sum::<f64>() / r.len() as f64;
            means.push(m);
            counts.push(r.len());
            ss.push(r.iter().map(|v| (v - m) * (v - m)).sum::<f64>());
        }
        let mut data = Data::new(x, means)?.with_counts(counts)?;
        data.ss = Some(ss);
        Ok(data)
    }

    /// Declares y_i to be the mean of `counts[i]` ≥ 1 episodes.
    pub fn with_counts(mut self, counts: Vec<usize>) -> Result<Data> {
        if counts.len() != self.y.len() {
            return Err(Error::Dimension {
                what: "counts (one per point)".into(),
                expected: self.y.len(),
                got: counts.len(),
            });
        }
        if let Some(i) = counts.iter().position(|&c| c == 0) {
            return Err(Error::InvalidData(format!(
                "counts[{i}] = 0 (must be >= 1)"
            )));
        }
        self.counts = counts.iter().map(|&c| c as f64).collect();
        Ok(self)
    }

    /// Evaluates a custom feature map at every point (needed when the noise
    /// model uses [`crate::Features::Custom`]). Errors name the point.
    pub fn with_features(mut self, map: &dyn FeatureMap) -> Result<Data> {
        let m = map.dim();
        if m == 0 {
            return Err(Error::InvalidParameter {
                name: "custom feature map dimension".into(),
                value: 0.0,
                why: "must be >= 1".into(),
            });
        }
        let n = self.y.len();
        let mut phi = vec![0.0; n * m];
        for i in 0..n {
            let out = &mut phi[i * m..(i + 1) * m];
            map.eval(&self.x[i * self.dim..(i + 1) * self.dim], out)
                .map_err(|source| Error::FeatureMap { index: i, source })?;
            if let Some(k) = out.iter().position(|v| !v.is_finite()) {
                return Err(Error::FeatureMap {
                    index: i,
                    source: format!("feature {k} = {} is not finite", out[k]).into(),
                });
            }
        }
        self.phi = Some((m, phi));
        Ok(self)
    }

    /// Number of observations.
    pub fn len(&self) -> usize {
        self.y.len()
    }
    /// Always false (empty data is rejected).
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }
    /// Input dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// Point i.
    pub fn x(&self, i: usize) -> &[f64] {
        &self.x[i * self.dim..(i + 1) * self.dim]
    }
    /// Observations.
    pub fn y(&self) -> &[f64] {
        &self.y
    }
    /// Replicate counts (1 unless set).
    pub fn counts(&self) -> &[f64] {
        &self.counts
    }
    /// One row per distinct point of `x` (bit-identical coordinates), the
    /// rows at it being its replicates ([`Data::from_replicates`]): the
    /// likelihood of every row, at the cost of the distinct points only.
    /// Points keep their order of first appearance.
    pub fn grouped(x: Vec<Vec<f64>>, y: Vec<f64>) -> Result<Data> {
        if x.len() != y.len() {
            return Err(Error::Dimension {
                what: "y (one value per point)".into(),
                expected: x.len(),
                got: y.len(),
            });
        }
        let mut pts: Vec<Vec<f64>> = Vec::new();
        let mut reps: Vec<Vec<f64>> = Vec::new();
        let mut at: std::collections::HashMap<Vec<u64>, usize> = std::collections::HashMap::new();
        for (p, v) in x.into_iter().zip(y) {
            let key: Vec<u64> = p.iter().map(|c| c.to_bits()).collect();
            let i = *at.entry(key).or_insert_with(|| {
                pts.push(p);
                reps.push(Vec::new());
                pts.len() - 1
            });
            reps[i].push(v);
        }
        Data::from_replicates(pts, &reps)
    }

    /// Within-point sums of squares, when built from replicates.
    pub fn sum_squares(&self) -> Option<&[f64]> {
        self.ss.as_deref()
    }
    /// The same data with the within-point spread dropped: the GP then
    /// sees only the means (with their counts), as ML on means does.
    pub fn means_only(mut self) -> Data {
        self.ss = None;
        self
    }
    /// Points as owned rows.
    pub fn points(&self) -> Vec<Vec<f64>> {
        self.x.chunks(self.dim).map(|c| c.to_vec()).collect()
    }
}

/// Why a CSV file could not be read; every message names the file and,
/// where there is one, its line and column.
#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    /// The file could not be read.
    #[error("cannot read {}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The system's error.
        #[source]
        source: std::io::Error,
    },
    /// The file has no header row.
    #[error("{}: empty file (needs a header row)", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// The file has a header and no data rows.
    #[error("{}: no data rows", path.display())]
    NoRows {
        /// The file.
        path: PathBuf,
    },
    /// A row has more or fewer cells than the header.
    #[error("{}:{line}: {cells} cells, the header has {header}", path.display())]
    Ragged {
        /// The file.
        path: PathBuf,
        /// 1-based line of the row.
        line: usize,
        /// Cells in the row.
        cells: usize,
        /// Cells in the header.
        header: usize,
    },
    /// A column that is needed is not in the header.
    #[error("{}: no column {wanted} (columns: {})", path.display(), columns.join(", "))]
    NoColumn {
        /// The file.
        path: PathBuf,
        /// The column, or the alternatives, wanted (quoted).
        wanted: String,
        /// The header's columns.
        columns: Vec<String>,
    },
    /// A cell that must be a number is not a finite one.
    #[error("{}:{line}: column \"{column}\": {text:?} is not a finite number", path.display())]
    NotNumber {
        /// The file.
        path: PathBuf,
        /// 1-based line of the row.
        line: usize,
        /// Column name.
        column: String,
        /// The cell as written.
        text: String,
    },
}

/// A CSV table with a header row: cells split at commas, trimmed and
/// unquoted; blank lines skipped. Every row has the header's number of
/// cells and there is at least one, so that a truncated or hand-edited file
/// is caught where it is wrong rather than as a bad fit.
#[derive(Debug, Clone)]
pub struct Csv {
    path: PathBuf,
    header: Vec<String>,
    /// (1-based line, cells).
    rows: Vec<(usize, Vec<String>)>,
}

fn split_line(line: &str) -> Vec<String> {
    line.split(',')
        .map(|c| c.trim().trim_matches('"').to_string())
        .collect()
}

impl Csv {
    /// Reads and checks `path`.
    pub fn read(path: &Path) -> std::result::Result<Csv, CsvError> {
        let text = std::fs::read_to_string(path).map_err(|source| CsvError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Csv::parse(path, &text)
    }

    /// Checks `text` as the contents of the file `path` (named in errors).
    pub fn parse(path: &Path, text: &str) -> std::result::Result<Csv, CsvError> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let (_, head) = lines.next().ok_or_else(|| CsvError::Empty {
            path: path.to_path_buf(),
        })?;
        let header = split_line(head);
        let mut rows = Vec::new();
        for (i, l) in lines {
            let cells = split_line(l);
            if cells.len() != header.len() {
                return Err(CsvError::Ragged {
                    path: path.to_path_buf(),
                    line: i + 1,
                    cells: cells.len(),
                    header: header.len(),
                });
            }
            rows.push((i + 1, cells));
        }
        if rows.is_empty() {
            return Err(CsvError::NoRows {
                path: path.to_path_buf(),
            });
        }
        Ok(Csv {
            path: path.to_path_buf(),
            header,
            rows,
        })
    }

    /// The header's column names.
    pub fn header(&self) -> &[String] {
        &self.header
    }

    /// The first of `names` that is a column (`prior(…)` takes `y` or
    /// `return`).
    pub fn first_column<'a>(&self, names: &[&'a str]) -> std::result::Result<&'a str, CsvError> {
        names
            .iter()
            .find(|n| self.header.iter().any(|h| h == *n))
            .copied()
            .ok_or_else(|| self.no_column(names))
    }

    fn no_column(&self, names: &[&str]) -> CsvError {
        let wanted: Vec<String> = names.iter().map(|n| format!("{n:?}")).collect();
        CsvError::NoColumn {
            path: self.path.clone(),
            wanted: wanted.join(" or "),
            columns: self.header.clone(),
        }
    }

    /// The named columns as numbers, one `Vec` per row in `names`' order.
    pub fn numbers<S: AsRef<str>>(
        &self,
        names: &[S],
    ) -> std::result::Result<Vec<Vec<f64>>, CsvError> {
        let idx: Vec<usize> = names
            .iter()
            .map(|n| {
                self.header
                    .iter()
                    .position(|h| h == n.as_ref())
                    .ok_or_else(|| self.no_column(&[n.as_ref()]))
            })
            .collect::<std::result::Result<_, _>>()?;
        self.rows
            .iter()
            .map(|(line, cells)| {
                idx.iter()
                    .zip(names)
                    .map(|(&c, name)| {
                        let s = &cells[c];
                        match s.parse::<f64>() {
                            Ok(v) if v.is_finite() => Ok(v),
                            _ => Err(CsvError::NotNumber {
                                path: self.path.clone(),
                                line: *line,
                                column: name.as_ref().to_string(),
                                text: s.clone(),
                            }),
                        }
                    })
                    .collect()
            })
            .collect()
    }
}

#[cfg(test)]
mod csv_tests {
    use super::*;

    fn parse(text: &str) -> std::result::Result<Csv, CsvError> {
        Csv::parse(Path::new("d.csv"), text)
    }

    #[test]
    fn reads_columns_by_name_with_quotes_and_blank_lines() {
        let t = parse("\"a\", b ,y\n1,2,3\n\n4, \"5\",6\n").expect("valid");
        assert_eq!(
            t.numbers(&["y", "a"]).unwrap(),
            vec![vec![3.0, 1.0], vec![6.0, 4.0]]
        );
        assert_eq!(t.first_column(&["y", "return"]).unwrap(), "y");
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let e = parse("a,y\n1,2\n\n3\n").unwrap_err().to_string();
        assert_eq!(e, "d.csv:4: 1 cells, the header has 2");
        let e = parse("a,y\n1,2\n1,x\n")
            .unwrap()
            .numbers(&["y"])
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "d.csv:3: column \"y\": \"x\" is not a finite number"
        );
        let e = parse("a,y\n1,inf\n").unwrap().numbers(&["y"]).unwrap_err();
        assert!(e.to_string().contains("d.csv:2"), "{e}");
        let t = parse("a,b\n1,2\n").unwrap();
        let e = t.first_column(&["y", "return"]).unwrap_err().to_string();
        assert_eq!(e, "d.csv: no column \"y\" or \"return\" (columns: a, b)");
        let e = t.numbers(&["lambda"]).unwrap_err().to_string();
        assert_eq!(e, "d.csv: no column \"lambda\" (columns: a, b)");
        assert_eq!(
            parse("\n\n").unwrap_err().to_string(),
            "d.csv: empty file (needs a header row)"
        );
        assert_eq!(
            parse("a,b\n").unwrap_err().to_string(),
            "d.csv: no data rows"
        );
    }
}
