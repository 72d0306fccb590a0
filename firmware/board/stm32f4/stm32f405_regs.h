/* stm32f405_regs.h: the STM32F405 / Cortex-M4 registers this board uses (addresses from RM0090 and the ARMv7-M ARM). */
#ifndef AEROCTL_STM32F405_REGS_H
#define AEROCTL_STM32F405_REGS_H

#include <stdint.h>

#define REG32(addr) (*(volatile uint32_t *)(uintptr_t)(addr))

/* ---- Cortex-M4 system control space ---- */
#define SYST_CSR           REG32(0xE000E010u)
#define SYST_RVR           REG32(0xE000E014u)
#define SYST_CVR           REG32(0xE000E018u)
#define SYST_CSR_ENABLE    (1u << 0)
#define SYST_CSR_TICKINT   (1u << 1)
#define SYST_CSR_CLKSOURCE (1u << 2) /* processor clock */
#define SYST_CSR_COUNTFLAG (1u << 16)

#define NVIC_ISER(n)       REG32(0xE000E100u + 4u * (n))
#define NVIC_ICER(n)       REG32(0xE000E180u + 4u * (n))
#define NVIC_IPR_BYTE(irq) (*(volatile uint8_t *)(uintptr_t)(0xE000E400u + (irq)))

#define SCB_VTOR                 REG32(0xE000ED08u)
#define SCB_AIRCR                REG32(0xE000ED0Cu)
#define SCB_CCR                  REG32(0xE000ED14u)
#define SCB_SHPR3                REG32(0xE000ED20u) /* bits 31:24 SysTick priority */
#define SCB_CFSR                 REG32(0xE000ED28u)
#define SCB_HFSR                 REG32(0xE000ED2Cu)
#define SCB_MMFAR                REG32(0xE000ED34u)
#define SCB_BFAR                 REG32(0xE000ED38u)
#define SCB_CPACR                REG32(0xE000ED88u)
#define SCB_CPACR_CP10_CP11_FULL (0xFu << 20)
#define SCB_CCR_DIV_0_TRP        (1u << 4)

/* ---- RCC (0x4002 3800) ---- */
#define RCC_BASE             0x40023800u
#define RCC_CR               REG32(RCC_BASE + 0x00u)
#define RCC_PLLCFGR          REG32(RCC_BASE + 0x04u)
#define RCC_CFGR             REG32(RCC_BASE + 0x08u)
#define RCC_CIR              REG32(RCC_BASE + 0x0Cu)
#define RCC_CSR              REG32(RCC_BASE + 0x74u)
#define RCC_AHB1ENR          REG32(RCC_BASE + 0x30u)
#define RCC_APB1ENR          REG32(RCC_BASE + 0x40u)
#define RCC_APB2ENR          REG32(RCC_BASE + 0x44u)
#define RCC_CR_HSION         (1u << 0)
#define RCC_CR_HSIRDY        (1u << 1)
#define RCC_CR_HSEON         (1u << 16)
#define RCC_CR_HSERDY        (1u << 17)
#define RCC_CR_HSEBYP        (1u << 18)
#define RCC_CR_CSSON         (1u << 19)
#define RCC_CR_PLLON         (1u << 24)
#define RCC_CR_PLLRDY        (1u << 25)
#define RCC_PLLCFGR_SRC_HSE  (1u << 22)
#define RCC_CFGR_SW_PLL      2u
#define RCC_CFGR_SWS_SHIFT   2u
#define RCC_CFGR_HPRE_SHIFT  4u
#define RCC_CFGR_PPRE1_SHIFT 10u
#define RCC_CFGR_PPRE2_SHIFT 13u
#define RCC_CIR_CSSF         (1u << 7)
#define RCC_CIR_CSSC         (1u << 23)
#define RCC_CSR_LSION        (1u << 0)
#define RCC_CSR_LSIRDY       (1u << 1)
#define RCC_CSR_RMVF         (1u << 24)
#define RCC_CSR_RESET_FLAGS  (0xFEu << 24) /* BORRSTF..LPWRRSTF, bits 25-31 */
#define RCC_CSR_BORRSTF      (1u << 25)
#define RCC_CSR_PINRSTF      (1u << 26)
#define RCC_CSR_PORRSTF      (1u << 27)
#define RCC_CSR_SFTRSTF      (1u << 28)
#define RCC_CSR_IWDGRSTF     (1u << 29)
#define RCC_CSR_WWDGRSTF     (1u << 30)
#define RCC_CSR_LPWRRSTF     (1u << 31)
#define RCC_APB1ENR_TIM2EN   (1u << 0)
#define RCC_APB1ENR_TIM3EN   (1u << 1)
#define RCC_APB1ENR_TIM4EN   (1u << 2)
#define RCC_APB1ENR_TIM5EN   (1u << 3)
#define RCC_APB1ENR_USART2EN (1u << 17)
#define RCC_APB1ENR_USART3EN (1u << 18)
#define RCC_APB1ENR_PWREN    (1u << 28)
#define RCC_APB2ENR_USART1EN (1u << 4)

/* ---- Flash interface (0x4002 3C00) ---- */
#define FLASH_BASE_R              0x40023C00u
#define FLASH_ACR                 REG32(FLASH_BASE_R + 0x00u)
#define FLASH_KEYR                REG32(FLASH_BASE_R + 0x04u)
#define FLASH_OPTKEYR             REG32(FLASH_BASE_R + 0x08u)
#define FLASH_SR                  REG32(FLASH_BASE_R + 0x0Cu)
#define FLASH_CR                  REG32(FLASH_BASE_R + 0x10u)
#define FLASH_OPTCR               REG32(FLASH_BASE_R + 0x14u)
#define FLASH_KEY1                0x45670123u
#define FLASH_KEY2                0xCDEF89ABu
#define FLASH_OPTKEY1             0x08192A3Bu
#define FLASH_OPTKEY2             0x4C5D6E7Fu
#define FLASH_OPTCR_OPTLOCK       (1u << 0)
#define FLASH_OPTCR_OPTSTRT       (1u << 1)
#define FLASH_OPTCR_BOR_LEV_SHIFT 2u
#define FLASH_OPTCR_BOR_LEV_MASK  (3u << 2)
#define FLASH_OPTCR_BOR_LEVEL3    (0u << 2) /* 00: reset below ~2.8 V (DS8626 VBOR3) */
#define FLASH_ACR_LATENCY_MASK    0xFu
#define FLASH_ACR_PRFTEN          (1u << 8)
#define FLASH_ACR_ICEN            (1u << 9)
#define FLASH_ACR_DCEN            (1u << 10)
#define FLASH_ACR_ICRST           (1u << 11)
#define FLASH_ACR_DCRST           (1u << 12)
#define FLASH_SR_EOP              (1u << 0)
#define FLASH_SR_OPERR            (1u << 1)
#define FLASH_SR_WRPERR           (1u << 4)
#define FLASH_SR_PGAERR           (1u << 5)
#define FLASH_SR_PGPERR           (1u << 6)
#define FLASH_SR_PGSERR           (1u << 7)
#define FLASH_SR_ERRORS           (FLASH_SR_OPERR | FLASH_SR_WRPERR | FLASH_SR_PGAERR | FLASH_SR_PGPERR | FLASH_SR_PGSERR)
#define FLASH_SR_BSY              (1u << 16)
#define FLASH_CR_PG               (1u << 0)
#define FLASH_CR_SER              (1u << 1)
#define FLASH_CR_SNB_SHIFT        3u
#define FLASH_CR_PSIZE_X8         (0u << 8)
#define FLASH_CR_PSIZE_X32        (2u << 8)
#define FLASH_CR_STRT             (1u << 16)
#define FLASH_CR_LOCK             (1u << 31)

/* ---- GPIO ---- */
#define GPIOA_BASE       0x40020000u
#define GPIOB_BASE       0x40020400u
#define GPIO_BASE(port)  (GPIOA_BASE + 0x400u * (port)) /* port 0 = A .. 8 = I */
#define GPIO_BSRR(b)     REG32((b) + 0x18u)
#define GPIO_MODE_OUTPUT 1u
#define GPIO_MODER(b)    REG32((b) + 0x00u)
#define GPIO_OSPEEDR(b)  REG32((b) + 0x08u)
#define GPIO_PUPDR(b)    REG32((b) + 0x0Cu)
#define GPIO_AFRL(b)     REG32((b) + 0x20u)
#define GPIO_AFRH(b)     REG32((b) + 0x24u)
#define GPIO_MODE_AF     2u
#define GPIO_PULL_UP     1u

/* ---- General-purpose timers TIM2..TIM5 ---- */
#define TIM2_BASE             0x40000000u
#define TIM3_BASE             0x40000400u
#define TIM4_BASE             0x40000800u
#define TIM5_BASE             0x40000C00u
#define TIM_CR1(b)            REG32((b) + 0x00u)
#define TIM_SMCR(b)           REG32((b) + 0x08u)
#define TIM_DIER(b)           REG32((b) + 0x0Cu)
#define TIM_SR(b)             REG32((b) + 0x10u)
#define TIM_EGR(b)            REG32((b) + 0x14u)
#define TIM_CCMR1(b)          REG32((b) + 0x18u)
#define TIM_CCER(b)           REG32((b) + 0x20u)
#define TIM_CNT(b)            REG32((b) + 0x24u)
#define TIM_PSC(b)            REG32((b) + 0x28u)
#define TIM_ARR(b)            REG32((b) + 0x2Cu)
#define TIM_CCR1(b)           REG32((b) + 0x34u)
#define TIM_CR1_CEN           (1u << 0)
#define TIM_CR1_ARPE          (1u << 7)
#define TIM_EGR_UG            (1u << 0)
#define TIM_SMCR_SMS_ENCODER3 3u /* count on both TI1 and TI2 edges: x4 */
#define TIM_CCMR1_CC1S_TI1    (1u << 0)
#define TIM_CCMR1_IC1F_SHIFT  4u
#define TIM_CCMR1_CC2S_TI2    (1u << 8)
#define TIM_CCMR1_IC2F_SHIFT  12u
#define TIM_CCMR1_OC1PE       (1u << 3) /* CCR1 preload: new pulse latched at the next frame */
#define TIM_CCMR1_OC1M_PWM1   (6u << 4)
#define TIM_CCER_CC1E         (1u << 0)

/* ---- USART ---- */
#define USART1_BASE      0x40011000u
#define USART2_BASE      0x40004400u
#define USART3_BASE      0x40004800u
#define USART_SR(b)      REG32((b) + 0x00u)
#define USART_DR(b)      REG32((b) + 0x04u)
#define USART_BRR(b)     REG32((b) + 0x08u)
#define USART_CR1(b)     REG32((b) + 0x0Cu)
#define USART_SR_ORE     (1u << 3)
#define USART_SR_RXNE    (1u << 5)
#define USART_SR_TC      (1u << 6)
#define USART_SR_TXE     (1u << 7)
#define USART_CR1_RE     (1u << 2)
#define USART_CR1_TE     (1u << 3)
#define USART_CR1_RXNEIE (1u << 5)
#define USART_CR1_TXEIE  (1u << 7)
#define USART_CR1_UE     (1u << 13)

/* ---- IRQ numbers (vector = 16 + irq) ---- */
#define IRQ_USART1     37u
#define IRQ_USART2     38u
#define IRQ_USART3     39u
#define IRQ_COUNT_F405 82u

/* ---- Independent watchdog (0x4000 3000), clocked by the ~32 kHz LSI ---- */
#define IWDG_BASE       0x40003000u
#define IWDG_KR         REG32(IWDG_BASE + 0x00u)
#define IWDG_PR         REG32(IWDG_BASE + 0x04u)
#define IWDG_RLR        REG32(IWDG_BASE + 0x08u)
#define IWDG_SR         REG32(IWDG_BASE + 0x0Cu)
#define IWDG_KEY_RELOAD 0xAAAAu
#define IWDG_KEY_ACCESS 0x5555u
#define IWDG_KEY_START  0xCCCCu
#define IWDG_SR_PVU     (1u << 0)
#define IWDG_SR_RVU     (1u << 1)

/* ---- Debug MCU: freeze the watchdog while a probe halts the core ---- */
#define DBGMCU_APB1_FZ               REG32(0xE0042008u)
#define DBGMCU_APB1_FZ_DBG_IWDG_STOP (1u << 12)

/* ---- Memory ---- */
#define FLASH_SECTOR_16K_BYTES 0x4000u

#endif /* AEROCTL_STM32F405_REGS_H */
