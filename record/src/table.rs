//! A run's time series in memory: named columns of equal length, one row per tick.

/// Named columns of equal length, one row per tick.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Record {
    pub names: Vec<String>,
    pub columns: Vec<Vec<f64>>,
}

impl Record {
    /// The column called `name`, if recorded.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.names.iter().position(|n| n == name).map(|i| self.columns[i].as_slice())
    }

    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, Vec::len)
    }

    /// Rows as CSV with a header line (full `f64` precision).
    pub fn to_csv(&self) -> String {
        let mut s = self.names.join(",");
        s.push('\n');
        for r in 0..self.rows() {
            let row: Vec<String> = self.columns.iter().map(|c| format!("{:?}", c[r])).collect();
            s.push_str(&row.join(","));
            s.push('\n');
        }
        s
    }
}
