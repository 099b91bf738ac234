#pragma once
//! \file statistics.h
//! \brief osteomap's one definition of quantiles, medians and the MAD, and the exact order-statistics
//! selection behind them. Public (core), so that every module — the methods, the reports, the program, a
//! caller's code — uses the same definition; every median or percentile of osteomap comes from here.
//!
//! **Definition (the only one).** For a sample of n values sorted as x_0 ≤ … ≤ x_{n−1} and a probability
//! p in [0, 1], let h = p·(n − 1), a = ⌊h⌋, f = h − a. Then
//!
//!     quantile(p) = x_a + f·(x_{a+1} − x_a)        (x_{a+1} := x_a when a = n − 1)
//!
//! i.e. linear interpolation between order statistics: Hyndman & Fan (1996) type 7, the default of numpy
//! (`numpy.quantile(..., method="linear")`) and of R. median = quantile(0.5) (the mean of the two middle
//! values for even n); a percentile P is quantile(P / 100). Results equal numpy's to rounding (numpy
//! evaluates x_{a+1} − (x_{a+1} − x_a)·(1 − f) when f ≥ ½).
//!
//! **Contract.** Values are `float` or `double`; NaN is refused (InvalidInput: drop NaNs first, as
//! describe_values does); ±∞ are ordered as usual and enter the formula with IEEE arithmetic (0·∞ and
//! ∞ − ∞ are NaN, so a quantile at or next to an infinite order statistic can be NaN). An empty sample
//! gives NaN. The selections are exact (no histogram
//! approximation) and deterministic: the same sample in the same order gives the same bits. Cost O(n):
//! bucket selection from 4096 values on, `std::nth_element` below.
//!
//! **MAD.** mad(values) = median(|x_i − median(values)|), unscaled; × kMadToSigma estimates σ for normal
//! data.
//!
//! Users switching to this header: a "lower median" (the element at ⌊(n − 1)/2⌋, no interpolation) is
//! *not* this median for even n; use median() unless the exact element is needed, and say so.
#include <cstddef>
#include <vector>

namespace osteomap {

//! 1 / Φ⁻¹(3/4): the MAD of normal data times this constant estimates its standard deviation.
inline constexpr double kMadToSigma = 1.482602218505602;

//! Type-7 quantile of `values` at p ∈ [0, 1] (see the file comment). Takes the sample by value (it is
//! reordered). \throw InvalidInput on a NaN value or p outside [0, 1].
double quantile(std::vector<double> values, double p);
double quantile(std::vector<float> values, double p);

//! Type-7 quantiles at several probabilities at once (one selection pass), in the order of `ps`.
//! Reorders `values`. \throw InvalidInput on a NaN value or a p outside [0, 1].
std::vector<double> quantiles_in_place(std::vector<double>& values, const std::vector<double>& ps);
std::vector<double> quantiles_in_place(std::vector<float>& values, const std::vector<double>& ps);

//! quantile(values, 0.5): the middle value, or the mean of the two middle values for even n.
double median(std::vector<double> values);

//! Median absolute deviation from the median, unscaled (× kMadToSigma for a σ estimate). NaN when empty.
double mad(std::vector<double> values);

//! The exact values of the given ranks (0-based, in ascending order of value) of `values`, which must hold
//! no NaN: out[q] is the ranks[q]-th smallest value. Reorders `values`. Ranks must be < values.size() and
//! may repeat or come in any order. O(n): the values are counted into 4096 buckets by a monotone map of
//! their value (every bucket a range of values, so ranks map to buckets through the counts), then each rank
//! is selected within its bucket; on samples whose range is not finite and positive (all equal, or ±∞
//! present) or of fewer than 4096 values, by `std::nth_element` over the ranks, nearest the middle first.
void order_statistics(std::vector<double>& values, const std::vector<std::size_t>& ranks, double* out);
void order_statistics(std::vector<float>& values, const std::vector<std::size_t>& ranks, double* out);

}  // namespace osteomap
