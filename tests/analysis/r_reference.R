# The rank tests of tests.csv computed by R itself, for test_r_reference.py.
#
#   Rscript r_reference.R MEANS.csv OUT.csv
#
# MEANS.csv: case, scenario, item, participant, planner, planner_rank, value (a C99 hex float, so
# that R reads the very doubles the package compared). Per case, scenario and item: Friedman over
# the participants with every planner (three planners or more), then every pair of planners in
# planner_rank order with wilcox.test(paired = TRUE) as R's default and as each explicit variant,
# and p.adjust(method = "holm") over each variant's pairwise p-values. Numbers go out as hex
# floats too; a test that R cannot run (as the package refuses it) is left out.
args <- commandArgs(trailingOnly = TRUE)
means <- read.csv(args[1], colClasses = "character")
means$value <- as.numeric(means$value)
means$planner_rank <- as.integer(means$planner_rank)

hex <- function(x) ifelse(is.na(x), "NA", sprintf("%a", x))
rows <- list()
add <- function(...) rows[[length(rows) + 1]] <<- data.frame(..., stringsAsFactors = FALSE)

variants <- list(
  "r-default" = list(),
  "normal" = list(exact = FALSE, correct = FALSE),
  "normal-corrected" = list(exact = FALSE, correct = TRUE),
  "exact" = list(exact = TRUE)
)

for (family in split(means, list(means$case, means$scenario, means$item), drop = TRUE)) {
  planners <- unique(family$planner[order(family$planner_rank)])
  wide <- reshape(family[, c("participant", "planner", "value")], idvar = "participant",
                  timevar = "planner", direction = "wide")
  colnames(wide) <- sub("^value\\.", "", colnames(wide))
  key <- list(case = family$case[1], scenario = family$scenario[1], item = family$item[1])
  if (length(planners) >= 3) {
    complete <- as.matrix(na.omit(wide[, planners]))
    if (nrow(complete) >= 2 && any(complete != complete[, 1])) {
      test <- friedman.test(complete)
      add(key, test = "friedman", planner_a = "", planner_b = "", variant = "",
          statistic = hex(unname(test$statistic)), p = hex(test$p.value), p_holm = "NA",
          r_method = test$method)
    }
  }
  pairs <- combn(planners, 2)
  tested <- list()
  for (j in seq_len(ncol(pairs))) {
    both <- na.omit(wide[, pairs[, j]])
    d <- both[[1]] - both[[2]]
    if (length(d) >= 2 && any(d != 0)) {
      tested[[length(tested) + 1]] <- list(pair = pairs[, j], both = both)
    }
  }
  exact_possible <- all(sapply(tested, function(t) {
    d <- t$both[[1]] - t$both[[2]]
    all(d != 0) && !anyDuplicated(abs(d))
  }))
  for (variant in names(variants)) {
    # R's exact = TRUE falls back to the normal with ties or zeros: only whole families without
    # either are compared, so that the Holm families match
    if (length(tested) == 0 || (variant == "exact" && !exact_possible)) next
    found <- lapply(tested, function(t) {
      call <- c(list(t$both[[1]], t$both[[2]], paired = TRUE), variants[[variant]])
      list(a = t$pair[1], b = t$pair[2], test = suppressWarnings(do.call(wilcox.test, call)))
    })
    adjusted <- p.adjust(sapply(found, function(f) f$test$p.value), method = "holm")
    for (k in seq_along(found)) {
      test <- found[[k]]$test
      add(key, test = "wilcoxon", planner_a = found[[k]]$a, planner_b = found[[k]]$b,
          variant = variant, statistic = hex(unname(test$statistic)), p = hex(test$p.value),
          p_holm = hex(adjusted[k]), r_method = test$method)
    }
  }
}
write.csv(do.call(rbind, rows), args[2], row.names = FALSE)
